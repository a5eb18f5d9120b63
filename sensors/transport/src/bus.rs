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

mod inlet;
mod outlet;
mod tally;
pub use inlet::*;
pub use outlet::*;
pub use tally::*;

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
    /// Endpoints to connect to, e.g. `tcp/192.168.1.5:7447` (defaults: [`BusConfig::endpoints`]).
    pub connect: Vec<String>,
    /// Endpoints to listen on (defaults: [`BusConfig::endpoints`]).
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
    /// The Zenoh configuration file at `path` is unusable; `message` says why.
    #[error("{}: not a usable Zenoh configuration: {message}", path.display())]
    ConfigFile {
        /// The configuration file.
        path: PathBuf,
        /// Zenoh's error.
        message: String,
    },
    /// The configuration value of `field` is refused or cannot be made; `message` says why.
    #[error("{field}: {message}")]
    Config {
        /// The configuration field (e.g. `listen/endpoints`).
        field: String,
        /// Why it is refused.
        message: String,
    },
    /// The Zenoh session cannot be opened on these endpoints.
    #[error("cannot open the Zenoh session (listen {listen:?}, connect {connect:?}): {message}")]
    Open {
        /// Endpoints it was to listen on.
        listen: Vec<String>,
        /// Endpoints it was to connect to.
        connect: Vec<String>,
        /// Zenoh's error.
        message: String,
    },
    /// Declaring, publishing or receiving on `key` (or closing the session) failed; `message` says
    /// why.
    #[error("{key}: {message}")]
    Key {
        /// The key (`session` when closing the session).
        key: String,
        /// Why it failed.
        message: String,
    },
    /// `keys` still had no subscriber after waiting `waited_s` (s).
    #[error("no subscriber on {keys:?} after {waited_s} s")]
    NoSubscriber {
        /// Keys still without a subscriber.
        keys: Vec<String>,
        /// How long it waited (s).
        waited_s: f64,
    },
    /// Fewer bench sinks than asked for were alive when the wait ran out.
    #[error("{live} of the {count} bench sinks asked for alive after {waited_s} s")]
    TooFewSinks {
        /// Sinks alive at the end of the wait.
        live: usize,
        /// Sinks asked for.
        count: usize,
        /// How long it waited (s).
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
    /// Opens a Zenoh session of `role` with `config`'s endpoints and options.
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

    /// The underlying Zenoh session.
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

#[cfg(test)]
mod tests;
