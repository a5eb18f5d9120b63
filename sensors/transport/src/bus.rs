//! The bus: Zenoh sessions set up the bench's way, an [`Outlet`] that publishes encoded
//! messages on their keys and an [`Inlet`] that receives everything under a namespace.
//!
//! Defaults keep every byte on the machine: peer mode, multicast scouting off, a source listening
//! on [`DEFAULT_ENDPOINT`] (loopback) and sinks connecting to it, each listening on an ephemeral
//! loopback port ([`SINK_LISTEN`]) so that sinks reach each other too.
//! `--connect`/`--listen` endpoints or a Zenoh configuration file open it to other machines.
//!
//! Every sample carries its payload's type as the Zenoh encoding (`application/cdr;<type>`) and a
//! 16-byte attachment: the publisher's per-key sequence number (u64 LE, from 0) and its wall
//! clock at sending (u64 LE, ns since the Unix epoch), from which a sink counts gaps and
//! reordering and measures latency. A source ends a run with an [`EndOfStream`] on
//! `<ns>/bench/end_of_stream` that says how many messages it published on each key, so a sink
//! knows when it has everything and what, if anything, was lost.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use zenoh::Wait;
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample};

use crate::messages::Encoded;
use crate::ros2::RmwZenoh;
use crate::topics::Topics;

/// Where a source listens and a sink connects when no endpoint is given.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Where a sink listens when not told: an ephemeral port on loopback.
pub const SINK_LISTEN: &str = "tcp/127.0.0.1:0";

/// A loopback endpoint on a port free right now (for private buses in one process and tests;
/// another program may take the port before it is listened on).
pub fn free_loopback_endpoint() -> Result<String, BusError> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| BusError::Config {
            field: "listen/endpoints".into(),
            message: format!("no free loopback port: {e}"),
        })?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// Which side of the bus a session is on; it picks the default endpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Publishes sensors (sim, replay): listens on [`DEFAULT_ENDPOINT`].
    Source,
    /// Consumes them (record, monitor): connects to [`DEFAULT_ENDPOINT`], listens on loopback.
    Sink,
}

/// The user's bus options: endpoints override the defaults and the configuration file.
#[derive(Debug, Clone)]
pub struct BusConfig {
    pub connect: Vec<String>,
    pub listen: Vec<String>,
    /// A Zenoh JSON5 configuration file; without it, peer mode with multicast scouting off.
    pub config_file: Option<PathBuf>,
    /// Let Zenoh move large payloads through shared memory between processes on one machine
    /// (its default); `false` sends every byte over the TCP link.
    pub shared_memory: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            connect: Vec::new(),
            listen: Vec::new(),
            config_file: None,
            shared_memory: true,
        }
    }
}

/// What can go wrong on the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("{}: not a usable Zenoh configuration: {message}", path.display())]
    ConfigFile { path: PathBuf, message: String },
    #[error("{field}: {message}")]
    Config { field: String, message: String },
    #[error("cannot open the Zenoh session (listen {listen:?}, connect {connect:?}): {message}")]
    Open {
        listen: Vec<String>,
        connect: Vec<String>,
        message: String,
    },
    #[error("{key}: {message}")]
    Key { key: String, message: String },
    #[error("no subscriber on {keys:?} after {waited_s} s")]
    NoSubscriber { keys: Vec<String>, waited_s: f64 },
    #[error("{live} of the {count} bench sinks asked for alive after {waited_s} s")]
    TooFewSinks {
        live: usize,
        count: usize,
        waited_s: f64,
    },
}

fn set(config: &mut zenoh::Config, field: &str, json5: &str) -> Result<(), BusError> {
    config
        .insert_json5(field, json5)
        .map_err(|e| BusError::Config {
            field: field.to_string(),
            message: e.to_string(),
        })
}

impl BusConfig {
    /// The endpoints a session of `role` listens on and connects to. A sink listens on an
    /// ephemeral loopback port unless told otherwise, so that sinks reach each other through
    /// Zenoh's gossip (a recorder records what a monitor publishes) without opening anything
    /// beyond the machine.
    pub fn endpoints(&self, role: Role) -> (Vec<String>, Vec<String>) {
        if self.config_file.is_some() {
            return (self.listen.clone(), self.connect.clone());
        }
        let given = !self.listen.is_empty() || !self.connect.is_empty();
        let (listen, connect) = match (role, given) {
            (_, true) => (self.listen.clone(), self.connect.clone()),
            (Role::Source, false) => (vec![DEFAULT_ENDPOINT.into()], vec![]),
            (Role::Sink, false) => (vec![], vec![DEFAULT_ENDPOINT.into()]),
        };
        match (role, listen.is_empty()) {
            (Role::Sink, true) => (vec![SINK_LISTEN.into()], connect),
            _ => (listen, connect),
        }
    }

    /// The Zenoh configuration of a session of `role`.
    pub fn zenoh_config(&self, role: Role) -> Result<zenoh::Config, BusError> {
        let mut config = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| BusError::ConfigFile {
                path: path.clone(),
                message: e.to_string(),
            })?,
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "mode", r#""peer""#)?;
                set(&mut c, "scouting/multicast/enabled", "false")?;
                c
            }
        };
        if !self.shared_memory {
            set(&mut config, "transport/shared_memory/enabled", "false")?;
        }
        let (listen, connect) = self.endpoints(role);
        let json = |v: &Vec<String>| serde_json::to_string(v).expect("strings serialise");
        if self.config_file.is_none() || !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", &json(&listen))?;
        }
        if self.config_file.is_none() || !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", &json(&connect))?;
            // A sink may start before its source: keep trying, briskly.
            set(
                &mut config,
                "connect/retry",
                r#"{ period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2 }"#,
            )?;
            set(&mut config, "connect/timeout_ms", "-1")?;
            set(&mut config, "connect/exit_on_failure", "false")?;
        }
        Ok(config)
    }
}

/// An open Zenoh session.
#[derive(Debug, Clone)]
pub struct Bus {
    session: zenoh::Session,
}

impl Bus {
    pub fn open(config: &BusConfig, role: Role) -> Result<Self, BusError> {
        let zenoh_config = config.zenoh_config(role)?;
        let (listen, connect) = config.endpoints(role);
        let session = zenoh::open(zenoh_config)
            .wait()
            .map_err(|e| BusError::Open {
                listen,
                connect,
                message: e.to_string(),
            })?;
        Ok(Self { session })
    }

    /// An outlet for a source named `source`; `lossless` blocks the publisher while a consumer
    /// is behind (lock-step), otherwise a message that cannot be queued is dropped.
    pub fn outlet(
        &self,
        topics: &Topics,
        source: &str,
        lossless: bool,
    ) -> Result<Outlet, BusError> {
        let end_key = topics.end_of_stream();
        let end = self
            .session
            .declare_publisher(end_key.clone())
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(CongestionControl::Block)
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|e| BusError::Key {
                key: end_key.clone(),
                message: e.to_string(),
            })?;
        Ok(Outlet {
            end,
            session: self.session.clone(),
            topics: topics.clone(),
            congestion: if lossless {
                CongestionControl::Block
            } else {
                CongestionControl::Drop
            },
            publishers: BTreeMap::new(),
            end_key,
            source: source.to_string(),
        })
    }

    /// Receives every message under `topics`' namespace; up to `capacity` samples wait in the
    /// queue, and while it is full the bus pushes back on the sources (lossless ones block).
    pub fn inlet(&self, topics: &Topics, capacity: usize) -> Result<Inlet, BusError> {
        self.inlet_from(topics, None, capacity)
    }

    /// As [`Bus::inlet`]; with `ros`, the namespace is read from a ROS 2 graph's rmw_zenoh keys
    /// in that domain instead (see [`crate::ros2`]), delivered as if on the bench's keys.
    pub fn inlet_from(
        &self,
        topics: &Topics,
        ros: Option<RmwZenoh>,
        capacity: usize,
    ) -> Result<Inlet, BusError> {
        let key = match ros {
            Some(r) => r.subscription(topics.namespace()),
            None => topics.everything(),
        };
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .with(zenoh::handlers::FifoChannel::new(capacity.max(1)))
            .wait()
            .map_err(|e| BusError::Key {
                key,
                message: e.to_string(),
            })?;
        let zid = self.session.zid().to_string();
        let token_key = topics.sink(&zid);
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| BusError::Key {
                key: token_key,
                message: e.to_string(),
            })?;
        Ok(Inlet {
            subscriber,
            session: self.session.clone(),
            topics: topics.clone(),
            zid,
            _token: token,
            end_key: topics.end_of_stream(),
            ros,
        })
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Closes the session, flushing what is queued.
    pub fn close(self) -> Result<(), BusError> {
        self.session.close().wait().map_err(|e| BusError::Key {
            key: "session".into(),
            message: e.to_string(),
        })
    }
}

/// Sends Zenoh's own log to stderr (stdout carries results): `RUST_LOG` if set, warnings and
/// errors otherwise.
pub fn init_logging() {
    use std::io::IsTerminal;
    // A sink that starts before its source is expected to wait: not worth a warning.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("warn,zenoh::net::runtime::orchestrator=error")
    });
    let subscriber = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .finish();
    let _ = tracing::subscriber::set_global_default(subscriber);
}

/// Wall clock in ns since the Unix epoch.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// What a source says when it has published everything.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EndOfStream {
    pub source: String,
    /// This run's id, under which sinks acknowledge it.
    pub stream: String,
    /// Messages published per key.
    pub published: BTreeMap<String, u64>,
}

struct KeyPublisher {
    publisher: Publisher<'static>,
    type_name: String,
    sequence: u64,
}

/// Publishes encoded messages, one Zenoh publisher per key.
pub struct Outlet {
    session: zenoh::Session,
    topics: Topics,
    /// The end-of-stream publisher: declared first, so that a source can wait for sinks before
    /// it has any sensor key.
    end: Publisher<'static>,
    congestion: CongestionControl,
    publishers: BTreeMap<String, KeyPublisher>,
    end_key: String,
    source: String,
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
    pub end: EndOfStream,
    pub unacknowledged: Vec<String>,
}

fn tracing_warn(message: &str) {
    eprintln!("bus: {message}");
}

/// One message as a sink received it.
#[derive(Debug, Clone)]
pub struct Received {
    pub topic: String,
    /// The type the sample's encoding names (`application/cdr;<type>`), if it names one.
    pub type_name: Option<String>,
    /// The publisher's sequence number and wall clock at sending, if attached.
    pub sequence: Option<u64>,
    pub sent_wall_ns: Option<u64>,
    pub received_wall_ns: u64,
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
    Message(Received),
    End(EndOfStream),
    /// A sample on the end-of-stream key that is not an [`EndOfStream`].
    BadControl {
        topic: String,
        message: String,
    },
}

/// Receives every message under a namespace, in arrival order.
pub struct Inlet {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    session: zenoh::Session,
    topics: Topics,
    zid: String,
    /// Says this sink is alive, so that a finishing source waits for its acknowledgement.
    _token: zenoh::liveliness::LivelinessToken,
    end_key: String,
    ros: Option<RmwZenoh>,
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

/// Delivery counts of one key.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct KeyTally {
    /// Messages received and accepted.
    pub received: u64,
    /// Messages refused (wrong type, malformed, inconsistent), each logged.
    pub dropped: u64,
    /// Jumps forward in the sequence and the messages they skipped.
    pub gaps: u64,
    pub missing: u64,
    /// Messages older than one already received.
    pub reordered: u64,
    /// Messages received again under the sequence number just received.
    pub duplicated: u64,
    /// Messages that came without a sequence number (e.g. through a ROS 2 bridge): received,
    /// but neither gaps nor order can be told for them.
    pub unsequenced: u64,
    #[serde(skip)]
    next: Option<u64>,
}

/// Delivery counts per key: what a sink checks "no loss, no reordering" with.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    pub keys: BTreeMap<String, KeyTally>,
}

impl Tally {
    /// Counts a message received on `topic` with publisher sequence `sequence`; a sequence of
    /// 0 is a new publisher (a new run on the same key) and restarts the count.
    pub fn receive(&mut self, topic: &str, sequence: Option<u64>) {
        let t = self.keys.entry(topic.to_string()).or_default();
        t.received += 1;
        if sequence.is_none() {
            t.unsequenced += 1;
        }
        if let Some(s) = sequence {
            match t.next {
                Some(next) if s > next => {
                    t.gaps += 1;
                    t.missing += s - next;
                }
                Some(next) if s + 1 == next && s != 0 => t.duplicated += 1,
                Some(next) if s < next && s != 0 => {
                    // Late: it fills a gap counted when its successor came.
                    t.reordered += 1;
                    t.missing = t.missing.saturating_sub(1);
                }
                _ => {}
            }
            if t.next.is_none_or(|n| s >= n || s == 0) {
                t.next = Some(s + 1);
            }
        }
    }

    /// Counts a message refused on `topic`.
    pub fn drop(&mut self, topic: &str) {
        self.keys.entry(topic.to_string()).or_default().dropped += 1;
    }

    /// Messages a source said it published but that did not arrive (received or dropped), per key.
    pub fn lost(&self, end: &EndOfStream) -> BTreeMap<String, u64> {
        end.published
            .iter()
            .filter_map(|(key, &n)| {
                let got = self
                    .keys
                    .get(key)
                    .map_or(0, |t| t.received + t.dropped - t.duplicated);
                (n > got).then(|| (key.clone(), n - got))
            })
            .collect()
    }

    pub fn total_received(&self) -> u64 {
        self.keys.values().map(|t| t.received).sum()
    }

    pub fn total_dropped(&self) -> u64 {
        self.keys.values().map(|t| t.dropped).sum()
    }

    pub fn total_gaps(&self) -> u64 {
        self.keys.values().map(|t| t.gaps).sum()
    }

    pub fn total_reordered(&self) -> u64 {
        self.keys.values().map(|t| t.reordered).sum()
    }

    pub fn total_duplicated(&self) -> u64 {
        self.keys.values().map(|t| t.duplicated).sum()
    }

    pub fn total_unsequenced(&self) -> u64 {
        self.keys.values().map(|t| t.unsequenced).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_stay_on_loopback_and_endpoints_override_them() {
        let c = BusConfig::default();
        assert_eq!(
            c.endpoints(Role::Source),
            (vec![DEFAULT_ENDPOINT.to_string()], vec![])
        );
        assert_eq!(
            c.endpoints(Role::Sink),
            (
                vec![SINK_LISTEN.to_string()],
                vec![DEFAULT_ENDPOINT.to_string()]
            )
        );
        let z = c.zenoh_config(Role::Sink).unwrap();
        assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(
            z.get_json("listen/endpoints").unwrap(),
            format!("[\"{SINK_LISTEN}\"]")
        );
        let c = BusConfig {
            listen: vec!["tcp/127.0.0.1:0".into()],
            ..Default::default()
        };
        assert_eq!(
            c.endpoints(Role::Sink),
            (vec!["tcp/127.0.0.1:0".to_string()], vec![])
        );
        let c = BusConfig {
            connect: vec!["tcp/127.0.0.1:9000".into()],
            ..Default::default()
        };
        assert_eq!(
            c.endpoints(Role::Sink).0,
            vec![SINK_LISTEN.to_string()],
            "a sink told only where to connect still listens on loopback"
        );
        let bad = BusConfig {
            connect: vec!["carrier-pigeon".into()],
            ..Default::default()
        };
        let e = bad.zenoh_config(Role::Sink).unwrap_err().to_string();
        assert!(e.starts_with("connect/endpoints"), "{e}");
    }

    #[test]
    fn a_sink_that_publishes_never_fills_its_own_inlet() {
        // The monitor's shape: one session subscribes to the namespace and publishes under it
        // from the thread that empties the inlet. Its own messages must not come back to it
        // (with a 4-sample queue, the fifth would block this thread for good).
        let bus = Bus::open(
            &BusConfig {
                listen: vec![free_loopback_endpoint().unwrap()],
                connect: vec![],
                config_file: None,
                shared_memory: false,
            },
            Role::Sink,
        )
        .unwrap();
        let topics = Topics::new("selftest");
        let inlet = bus.inlet(&topics, 4).unwrap();
        let mut outlet = bus.outlet(&topics, "monitor", true).unwrap();
        let msg = crate::messages::StringMessage { data: "x".into() };
        for k in 0..100 {
            outlet
                .publish(crate::messages::Encoded::new(
                    topics.quality(),
                    crate::messages::Time::from_nanoseconds(k),
                    &msg,
                ))
                .unwrap();
        }
        assert!(
            inlet
                .recv_timeout(Duration::from_millis(200))
                .unwrap()
                .is_none()
        );
        assert_eq!(outlet.published()[&topics.quality()], 100);
    }

    #[test]
    fn a_missing_config_file_is_named() {
        let c = BusConfig {
            config_file: Some("/nonexistent/zenoh.json5".into()),
            ..Default::default()
        };
        let e = c.zenoh_config(Role::Source).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/zenoh.json5: "), "{e}");
    }

    #[test]
    fn tally_counts_gaps_reordering_duplicates_and_restarts() {
        let mut t = Tally::default();
        for s in [0, 1, 2, 5, 4, 6, 6, 0, 1] {
            t.receive("k", Some(s));
        }
        let k = &t.keys["k"];
        assert_eq!(
            (k.received, k.gaps, k.missing, k.reordered, k.duplicated),
            (9, 1, 1, 1, 1)
        );
        let end = EndOfStream {
            source: "x".into(),
            stream: "1".into(),
            published: [("k".to_string(), 10), ("j".to_string(), 1)].into(),
        };
        assert_eq!(
            t.lost(&end),
            [("k".to_string(), 2), ("j".to_string(), 1)].into()
        );
    }
}
