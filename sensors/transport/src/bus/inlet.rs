//! The receiving side: an [`Inlet`] and what it delivers.

use super::*;

/// One message as a sink received it.
#[derive(Debug, Clone)]
pub struct Received {
    /// Its key: the bench's topic key (from rmw_zenoh: the key it stands for).
    pub topic: String,
    /// The type the sample's encoding names (`application/cdr;<type>`), if it names one.
    pub type_name: Option<String>,
    /// The publisher's sequence number and wall clock at sending, if attached.
    pub sequence: Option<u64>,
    /// The publisher's wall clock at sending, if attached (ns since the Unix epoch).
    pub sent_wall_ns: Option<u64>,
    /// This sink's wall clock at receipt (ns since the Unix epoch).
    pub received_wall_ns: u64,
    /// The payload: the message's CDR bytes.
    pub bytes: Vec<u8>,
}

impl Received {
    fn from_sample(sample: &Sample) -> Self {
        let attachment = sample.attachment().map(|a| a.to_bytes());
        Self::from_parts(
            sample.key_expr().as_str(),
            &sample.encoding().to_string(),
            attachment.as_deref(),
            sample.payload().to_bytes().into_owned(),
        )
    }

    /// A sample of a ROS 2 graph on rmw_zenoh, on the bench's key it stands for; `None` if its
    /// key is not an rmw_zenoh topic key of that domain.
    fn from_rmw_zenoh(sample: &Sample, ros: RmwZenoh) -> Option<Self> {
        let (topic, type_name) = ros.topic_and_type(sample.key_expr().as_str())?;
        let attachment = sample
            .attachment()
            .and_then(|a| crate::ros2::Attachment::parse(&a.to_bytes()));
        Some(Self {
            topic,
            type_name: Some(type_name),
            sequence: attachment.and_then(|a| u64::try_from(a.sequence).ok()),
            sent_wall_ns: attachment.and_then(|a| u64::try_from(a.source_time_ns).ok()),
            received_wall_ns: wall_ns(),
            bytes: sample.payload().to_bytes().into_owned(),
        })
    }

    /// A message from what a sample carries: its key, its encoding as text
    /// (`application/cdr;<type>`, or anything else: then no type), its attachment (the bench's
    /// 16 bytes: sequence and send time, little-endian; any other length: neither) and payload.
    pub fn from_parts(
        key: &str,
        encoding: &str,
        attachment: Option<&[u8]>,
        bytes: Vec<u8>,
    ) -> Self {
        let type_name = encoding
            .split_once(';')
            .map(|(_, schema)| schema.to_string())
            .filter(|s| !s.is_empty());
        let word = |i: usize| {
            attachment
                .filter(|a| a.len() == 16)
                .map(|a| u64::from_le_bytes(a[8 * i..8 * i + 8].try_into().expect("8 bytes")))
        };
        Self {
            topic: key.to_string(),
            type_name,
            sequence: word(0),
            sent_wall_ns: word(1),
            received_wall_ns: wall_ns(),
            bytes,
        }
    }

    /// Latency from the publisher's send to this receipt (same clock on one machine).
    pub fn latency(&self) -> Option<Duration> {
        self.sent_wall_ns
            .map(|s| Duration::from_nanos(self.received_wall_ns.saturating_sub(s)))
    }

    /// Its type (from the sample's encoding or, failing that, from its key) and its header's
    /// stamp, once its bytes decode as that type; else why it is refused.
    pub fn checked(&self) -> Result<(&str, crate::messages::Time), String> {
        let by_key = Topics::type_for(&self.topic);
        let type_name = match (self.type_name.as_deref(), by_key) {
            (Some(said), Some(expected)) if said != expected => {
                return Err(format!("carries {expected}, got a message of type {said}"));
            }
            (Some(said), _) => said,
            (None, Some(expected)) => expected,
            (None, None) => {
                return Err("no message type in the sample's encoding or its key".into());
            }
        };
        crate::messages::check(type_name, &self.bytes)
            .map(|stamp| (type_name, stamp))
            .map_err(|e| e.to_string())
    }
}

/// What an [`Inlet`] delivers.
#[derive(Debug, Clone)]
pub enum Delivery {
    /// A message on a data key.
    Message(Received),
    /// A source's end of stream (acknowledged to the source on receipt).
    End(EndOfStream),
    /// A sample on the end-of-stream key that is not an [`EndOfStream`].
    BadControl {
        /// The key it came on.
        topic: String,
        /// What is wrong with it.
        message: String,
    },
}

/// Receives every message under a namespace, in arrival order.
pub struct Inlet {
    pub(super) subscriber: Subscriber<FifoChannelHandler<Sample>>,
    pub(super) session: zenoh::Session,
    pub(super) topics: Topics,
    pub(super) zid: String,
    /// Says this sink is alive, so that a finishing source waits for its acknowledgement.
    pub(super) _token: zenoh::liveliness::LivelinessToken,
    pub(super) end_key: String,
    pub(super) ros: Option<RmwZenoh>,
}

impl std::fmt::Debug for Inlet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Inlet")
            .field("key", &self.subscriber.key_expr().as_str())
            .finish()
    }
}

impl Inlet {
    /// The next delivery, or `None` if nothing came within `timeout`. Other sinks'
    /// acknowledgements and the like are the bench's own traffic, not data: passed over.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Delivery>, BusError> {
        let deadline = Instant::now() + timeout;
        let sample = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let sample = self
                .subscriber
                .recv_timeout(left)
                .map_err(|e| BusError::Key {
                    key: self.subscriber.key_expr().as_str().to_string(),
                    message: e.to_string(),
                })?;
            match sample {
                Some(s)
                    if s.key_expr().as_str() != self.end_key
                        && self.topics.is_control(s.key_expr().as_str()) =>
                {
                    if left.is_zero() {
                        break None;
                    }
                }
                other => break other,
            }
        };
        Ok(sample.map(|s| {
            if s.key_expr().as_str() == self.end_key {
                let bytes = s.payload().to_bytes();
                match serde_json::from_slice::<EndOfStream>(&bytes) {
                    Ok(end) => {
                        // Every earlier sample has been taken out of the queue (and copied out
                        // of shared memory): the source may go.
                        let ack = self.topics.ack(&end.stream, &self.zid);
                        if let Err(e) = self.session.put(ack.clone(), Vec::<u8>::new()).wait() {
                            tracing_warn(&format!("{ack}: cannot acknowledge: {e}"));
                        }
                        Delivery::End(end)
                    }
                    Err(e) => Delivery::BadControl {
                        topic: self.end_key.clone(),
                        message: format!("not an end-of-stream message: {e}"),
                    },
                }
            } else {
                match self.ros {
                    Some(ros) => Received::from_rmw_zenoh(&s, ros).map_or_else(
                        || Delivery::BadControl {
                            topic: s.key_expr().as_str().to_string(),
                            message: "not an rmw_zenoh topic key (<domain>/<topic>/<type>/<hash>)"
                                .into(),
                        },
                        Delivery::Message,
                    ),
                    None => Delivery::Message(Received::from_sample(&s)),
                }
            }
        }))
    }
}
