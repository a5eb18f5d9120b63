//! The publishing side: an [`Outlet`] and the end-of-stream handshake it closes a run with.

use super::*;

/// What a source says when it has published everything.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EndOfStream {
    /// The source's name, as given to [`Bus::outlet`] (`sim`, `replay`, `camera`, …).
    pub source: String,
    /// This run's id, under which sinks acknowledge it.
    pub stream: String,
    /// Messages published per key.
    pub published: BTreeMap<String, u64>,
}

pub(super) struct KeyPublisher {
    pub(super) publisher: Publisher<'static>,
    pub(super) type_name: String,
    pub(super) sequence: u64,
}

/// Publishes encoded messages, one Zenoh publisher per key.
pub struct Outlet {
    pub(super) session: zenoh::Session,
    pub(super) topics: Topics,
    /// The end-of-stream publisher: declared first, so that a source can wait for sinks before
    /// it has any sensor key.
    pub(super) end: Publisher<'static>,
    pub(super) congestion: CongestionControl,
    pub(super) publishers: BTreeMap<String, KeyPublisher>,
    pub(super) end_key: String,
    pub(super) source: String,
}

impl std::fmt::Debug for Outlet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Outlet")
            .field("source", &self.source)
            .field("congestion", &self.congestion)
            .field("keys", &self.publishers.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl Outlet {
    /// Declares the publisher of `key` for messages of `type_name` (publishing declares it too).
    pub fn declare(&mut self, key: &str, type_name: &str) -> Result<(), BusError> {
        self.declare_with(key, type_name, self.congestion)
    }

    /// Declares `key` as one whose messages are never dropped, whatever the outlet's congestion
    /// control (a rare verdict beside frames that may be).
    pub fn declare_lossless(&mut self, key: &str, type_name: &str) -> Result<(), BusError> {
        self.declare_with(key, type_name, CongestionControl::Block)
    }

    fn declare_with(
        &mut self,
        key: &str,
        type_name: &str,
        congestion: CongestionControl,
    ) -> Result<(), BusError> {
        if let Some(p) = self.publishers.get(key) {
            if p.type_name != type_name {
                return Err(BusError::Key {
                    key: key.into(),
                    message: format!("carries {}, cannot also publish {type_name}", p.type_name),
                });
            }
            return Ok(());
        }
        let publisher = self
            .session
            .declare_publisher(key.to_string())
            .encoding(Encoding::APPLICATION_CDR.with_schema(type_name.to_string()))
            .congestion_control(congestion)
            // Never to this session's own subscribers: a sink that also publishes (the monitor)
            // would otherwise fill its own inlet from the thread that empties it, and stall.
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|e| BusError::Key {
                key: key.into(),
                message: e.to_string(),
            })?;
        self.publishers.insert(
            key.to_string(),
            KeyPublisher {
                publisher,
                type_name: type_name.to_string(),
                sequence: 0,
            },
        );
        Ok(())
    }

    /// Publishes one message on its key (its bytes move into the sample: no copy).
    pub fn publish(&mut self, message: Encoded) -> Result<(), BusError> {
        self.publish_bytes(&message.topic, &message.type_name, message.bytes)
    }

    /// Publishes CDR `bytes` of `type_name` on `key`.
    pub fn publish_bytes(
        &mut self,
        key: &str,
        type_name: &str,
        bytes: Vec<u8>,
    ) -> Result<(), BusError> {
        let sequence = self.reserve(key, type_name)?;
        self.send_as(key, bytes, sequence)
    }

    /// The next sequence number of `key`, counted as published (in the end of stream) whether
    /// or not anything is sent under it: with [`Outlet::send_as`], how a fault injector loses,
    /// repeats or reorders messages the way a link would.
    pub fn reserve(&mut self, key: &str, type_name: &str) -> Result<u64, BusError> {
        self.declare(key, type_name)?;
        let p = self.publishers.get_mut(key).expect("declared above");
        p.sequence += 1;
        Ok(p.sequence - 1)
    }

    /// Sends `bytes` on a declared `key` under `sequence` (one [`Outlet::reserve`] gave).
    pub fn send_as(&mut self, key: &str, bytes: Vec<u8>, sequence: u64) -> Result<(), BusError> {
        let Some(p) = self.publishers.get_mut(key) else {
            return Err(BusError::Key {
                key: key.into(),
                message: "not declared on this outlet".into(),
            });
        };
        let mut attachment = [0u8; 16];
        attachment[..8].copy_from_slice(&sequence.to_le_bytes());
        attachment[8..].copy_from_slice(&wall_ns().to_le_bytes());
        p.publisher
            .put(ZBytes::from(bytes))
            .attachment(ZBytes::from(attachment.to_vec()))
            .wait()
            .map_err(|e| BusError::Key {
                key: key.into(),
                message: e.to_string(),
            })
    }

    /// Waits until every declared key (and the end-of-stream key) has a subscriber, for at most
    /// `timeout`.
    pub fn wait_for_subscribers(&self, timeout: Duration) -> Result<(), BusError> {
        let start = Instant::now();
        loop {
            let mut missing = Vec::new();
            let keys = self
                .publishers
                .iter()
                .map(|(k, p)| (k, &p.publisher))
                .chain([(&self.end_key, &self.end)]);
            for (key, publisher) in keys {
                let matching = publisher
                    .matching_status()
                    .wait()
                    .map(|s| s.matching())
                    .unwrap_or(false);
                if !matching {
                    missing.push(key.clone());
                }
            }
            if missing.is_empty() {
                return Ok(());
            }
            if start.elapsed() >= timeout {
                return Err(BusError::NoSubscriber {
                    keys: missing,
                    waited_s: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The Zenoh ids of the bench sinks (record, monitor) alive on the bus now.
    pub fn live_sinks(&self) -> BTreeSet<String> {
        let sinks_key = self.topics.sink("*");
        let Ok(replies) = self.session.liveliness().get(sinks_key).wait() else {
            return BTreeSet::new();
        };
        let mut zids = BTreeSet::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Some(zid) = sample.key_expr().as_str().rsplit('/').next()
            {
                zids.insert(zid.to_string());
            }
        }
        zids
    }

    /// Waits until at least `count` bench sinks are alive, for at most `timeout`. A sink
    /// declares its subscription before its liveliness, so a sink seen here receives from the
    /// first message on.
    pub fn wait_for_sinks(&self, count: usize, timeout: Duration) -> Result<(), BusError> {
        let start = Instant::now();
        loop {
            let live = self.live_sinks().len();
            if live >= count {
                return Ok(());
            }
            if start.elapsed() >= timeout {
                return Err(BusError::TooFewSinks {
                    live,
                    count,
                    waited_s: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Messages published so far per key.
    pub fn published(&self) -> BTreeMap<String, u64> {
        self.publishers
            .iter()
            .map(|(k, p)| (k.clone(), p.sequence))
            .collect()
    }

    /// Says the run is over ([`EndOfStream`], always sent reliably and blocking), then waits up
    /// to [`Outlet::ACK_TIMEOUT`] until every live bench sink has acknowledged it — large
    /// payloads may still sit in this process's shared memory, which goes when it exits — and
    /// returns the counts it announced.
    pub fn finish(self) -> Result<Finished, BusError> {
        let key_err = |key: &str, e: &dyn std::fmt::Display| BusError::Key {
            key: key.to_string(),
            message: e.to_string(),
        };
        let stream = format!("{}-{}", self.session.zid(), wall_ns());
        let end = EndOfStream {
            source: self.source.clone(),
            stream: stream.clone(),
            published: self.published(),
        };
        let acks_key = self.topics.ack(&stream, "*");
        let acks = self
            .session
            .declare_subscriber(acks_key.clone())
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(|e| key_err(&acks_key, &e))?;
        let live_sinks = || self.live_sinks();
        let mut waiting = live_sinks();
        let json = serde_json::to_vec(&end).expect("counts serialise");
        self.end
            .put(json)
            .wait()
            .map_err(|e| key_err(&self.end_key, &e))?;
        let start = Instant::now();
        let mut checked = Instant::now();
        while !waiting.is_empty() && start.elapsed() < Self::ACK_TIMEOUT {
            if let Ok(Some(ack)) = acks.recv_timeout(Duration::from_millis(50))
                && let Some(zid) = ack.key_expr().as_str().rsplit('/').next()
            {
                waiting.remove(zid);
            }
            if checked.elapsed() > Duration::from_millis(250) {
                // A sink that went away will not answer.
                let live = live_sinks();
                waiting.retain(|z| live.contains(z));
                checked = Instant::now();
            }
        }
        Ok(Finished {
            end,
            unacknowledged: waiting.into_iter().collect(),
        })
    }

    /// How long [`Outlet::finish`] waits for the sinks' acknowledgements.
    pub const ACK_TIMEOUT: Duration = Duration::from_secs(30);
}

/// A finished run: what was announced, and the sinks that did not acknowledge it in time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finished {
    /// The end of stream the source announced.
    pub end: EndOfStream,
    /// Zenoh ids of the sinks, alive at the end, that did not acknowledge within
    /// [`Outlet::ACK_TIMEOUT`].
    pub unacknowledged: Vec<String>,
}

pub(super) fn tracing_warn(message: &str) {
    eprintln!("bus: {message}");
}
