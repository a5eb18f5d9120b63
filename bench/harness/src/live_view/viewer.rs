//! A viewer: a Foxglove WebSocket client written from the protocol's public specification
//! (foxglove/ws-protocol, `docs/spec.md`), not from the SDK — the subprotocol offered in the
//! handshake, `serverInfo` and `advertise` as JSON text frames, `subscribe` sent as JSON, and
//! each message as a binary frame: opcode 0x01, the subscription id (u32, little-endian), the
//! log time (u64 ns, little-endian), then the payload. The live view's tests and its cost
//! benchmark watch it with this.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The subprotocol this client speaks (v1 semantics: advertisements carry their schemas).
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// An advertised channel.
#[derive(Debug, Clone)]
pub struct Channel {
    /// The server's id of it.
    pub id: u64,
    /// Its topic.
    pub topic: String,
    /// Its message encoding (`json`, `protobuf`).
    pub encoding: String,
    /// Its schema's name.
    pub schema_name: String,
    /// Its schema's encoding (`jsonschema`, `protobuf`).
    pub schema_encoding: String,
}

/// A message received on a subscription.
#[derive(Debug, Clone)]
pub struct Received {
    /// The channel's topic.
    pub topic: String,
    /// Its log time, ns.
    pub log_time_ns: u64,
    /// The message.
    pub payload: Vec<u8>,
}

/// A connected client.
#[derive(Debug)]
pub struct Client {
    socket: WebSocket<TcpStream>,
    /// Channels advertised so far, by id.
    pub channels: BTreeMap<u64, Channel>,
    /// Subscription id → channel id.
    subscriptions: BTreeMap<u32, u64>,
    /// The `serverInfo` message.
    pub server_info: Option<serde_json::Value>,
}

impl Client {
    /// Connects to `ws://127.0.0.1:port`, retrying until `within` has passed (the server may
    /// still be starting).
    pub fn connect(port: u16, within: Duration) -> Result<Self, String> {
        let start = Instant::now();
        loop {
            match Self::try_connect(port) {
                Ok(c) => return Ok(c),
                Err(_) if start.elapsed() < within => {
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => return Err(format!("no Foxglove server on port {port}: {e}")),
            }
        }
    }

    fn try_connect(port: u16) -> Result<Self, String> {
        let stream = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
        stream
            .set_read_timeout(Some(Duration::from_millis(200)))
            .map_err(|e| e.to_string())?;
        let mut request = format!("ws://127.0.0.1:{port}/")
            .into_client_request()
            .map_err(|e| e.to_string())?;
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            SUBPROTOCOL.parse().expect("a header value"),
        );
        let (socket, response) =
            tungstenite::client::client(request, stream).map_err(|e| e.to_string())?;
        let agreed = response
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_string();
        if agreed != SUBPROTOCOL {
            return Err(format!("the server agreed to {agreed:?}"));
        }
        Ok(Self {
            socket,
            channels: BTreeMap::new(),
            subscriptions: BTreeMap::new(),
            server_info: None,
        })
    }

    /// Reads frames until `until` holds of the channels advertised, or `within` passes.
    pub fn await_channels(&mut self, within: Duration, until: impl Fn(&Self) -> bool) {
        let start = Instant::now();
        while !until(self) && start.elapsed() < within {
            let _ = self.read();
        }
    }

    /// Subscribes to every channel advertised, one subscription each.
    pub fn subscribe_all(&mut self) -> Result<(), String> {
        let subs: Vec<serde_json::Value> = self
            .channels
            .keys()
            .enumerate()
            .map(|(k, &id)| {
                self.subscriptions.insert(k as u32, id);
                serde_json::json!({"id": k as u32, "channelId": id})
            })
            .collect();
        let text = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
        self.socket
            .send(Message::text(text))
            .map_err(|e| e.to_string())
    }

    /// The next message on a subscription, `None` when nothing came within the read timeout or
    /// the frame was a control message; `Err` once the server has closed the connection.
    pub fn read(&mut self) -> Result<Option<Received>, String> {
        match self.socket.read() {
            Ok(Message::Text(t)) => {
                self.control(&t);
                Ok(None)
            }
            Ok(Message::Binary(b)) => Ok(self.data(&b)),
            Ok(_) => Ok(None),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(e.to_string()),
        }
    }

    fn control(&mut self, text: &str) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
            return;
        };
        match v["op"].as_str() {
            Some("serverInfo") => self.server_info = Some(v),
            Some("advertise") => {
                for c in v["channels"].as_array().into_iter().flatten() {
                    let s = |k: &str| c[k].as_str().unwrap_or_default().to_string();
                    let Some(id) = c["id"].as_u64() else {
                        continue;
                    };
                    self.channels.insert(
                        id,
                        Channel {
                            id,
                            topic: s("topic"),
                            encoding: s("encoding"),
                            schema_name: s("schemaName"),
                            schema_encoding: s("schemaEncoding"),
                        },
                    );
                }
            }
            Some("unadvertise") => {
                for id in v["channelIds"].as_array().into_iter().flatten() {
                    if let Some(id) = id.as_u64() {
                        self.channels.remove(&id);
                    }
                }
            }
            _ => {}
        }
    }

    fn data(&self, b: &[u8]) -> Option<Received> {
        // Opcode 0x01: message data.
        if b.len() < 13 || b[0] != 0x01 {
            return None;
        }
        let subscription = u32::from_le_bytes(b[1..5].try_into().ok()?);
        let log_time_ns = u64::from_le_bytes(b[5..13].try_into().ok()?);
        let channel = self.channels.get(self.subscriptions.get(&subscription)?)?;
        Some(Received {
            topic: channel.topic.clone(),
            log_time_ns,
            payload: b[13..].to_vec(),
        })
    }

    /// Every message until the server closes the connection or `within` passes.
    pub fn drain_all(&mut self, within: Duration) -> Vec<Received> {
        let start = Instant::now();
        let mut out = Vec::new();
        while start.elapsed() < within {
            match self.read() {
                Ok(Some(m)) => out.push(m),
                Ok(None) => {}
                Err(_) => break,
            }
        }
        out
    }

    /// Reads until the server closes the connection or `within` passes; messages and payload
    /// bytes received.
    pub fn count_all(&mut self, within: Duration) -> (u64, u64) {
        let start = Instant::now();
        let (mut messages, mut bytes) = (0, 0);
        while start.elapsed() < within {
            match self.read() {
                Ok(Some(m)) => {
                    messages += 1;
                    bytes += m.payload.len() as u64;
                }
                Ok(None) => {}
                Err(_) => break,
            }
        }
        (messages, bytes)
    }
}
