//! The server: one thread per client, each with its own observation history (a one-slot
//! [`NetworkPolicy`]) over a shared network. The openpi handshake: a msgpack metadata frame on
//! connect, then request/response msgpack maps; an error goes to that client as a text frame
//! followed by close code 1011, and the other clients are not affected. `GET /healthz` answers
//! `OK`.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use burn::prelude::*;
use reinbot_core::{CameraRole, ChunkExecution, Image, Processor};
use reinbot_model::NetworkPolicy;
use reinbot_model::{ReinboT, checkpoint};
use rmpv::Value;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::protocol::frame::CloseFrame;
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

use crate::ServeError;
use crate::numpy::{encode_f32, pack};
use crate::request::decode_request;

/// Which request fields feed the model.
#[derive(Debug, Clone)]
pub struct KeyMap {
    /// Request key of each model camera, in model camera order.
    pub cameras: Vec<String>,
    pub state: String,
    pub prompt: String,
    /// The scene state's key, read only when the model has a scene-state token.
    pub scene: String,
}

#[derive(Debug, Clone)]
pub struct ServeConfig {
    pub keys: Option<KeyMap>,
    /// Larger messages are refused (with an error to that client).
    pub max_message_bytes: usize,
    /// Clients must send `Authorization: Api-Key <key>` when set.
    pub api_key: Option<String>,
    /// Where [`Server::bind`] loads the network (`cpu` by default).
    pub device: reinbot_core::DeviceSpec,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            keys: None,
            max_message_bytes: 16 << 20,
            api_key: None,
            device: reinbot_core::DeviceSpec::CPU,
        }
    }
}

/// openpi's usual names where each camera's role is its own: the scene camera
/// `observation/image`, a gripper or wrist camera `observation/wrist_image`; otherwise each
/// camera under its dataset key with `/` for `.` (`observation/images/corner`).
pub fn default_keys(model: &reinbot_model::ModelConfig) -> KeyMap {
    let roles: Vec<CameraRole> = model
        .cameras
        .iter()
        .map(|c| CameraRole::of_key(&c.key))
        .collect();
    let distinct = roles.iter().collect::<std::collections::HashSet<_>>().len() == roles.len();
    KeyMap {
        cameras: model
            .cameras
            .iter()
            .zip(&roles)
            .map(|(c, role)| match (distinct, role) {
                (true, CameraRole::Gripper) => "observation/wrist_image".into(),
                (true, CameraRole::Static) => "observation/image".into(),
                (false, _) => c.key.replace('.', "/"),
            })
            .collect(),
        state: "observation/state".into(),
        prompt: "prompt".into(),
        scene: "observation/environment_state".into(),
    }
}

struct Shared {
    net: ReinboT,
    /// The network's device, where each connection's policy builds its inputs.
    device: Device,
    processor: Processor,
    keys: KeyMap,
    cfg: ServeConfig,
    metadata: Vec<u8>,
}

pub struct Server {
    listener: TcpListener,
    shared: Arc<Shared>,
}

impl Server {
    /// Loads the policy in `model` (a run or model directory) and binds `addr`.
    pub fn bind(addr: &str, model: &Path, cfg: ServeConfig) -> Result<Self, ServeError> {
        let dir = checkpoint::model_dir(model)?;
        let device = reinbot_model::device::open(cfg.device)?;
        let net = checkpoint::load(&dir, &device)?;
        let processor = checkpoint::processor(&dir)?;
        Self::with_policy(addr, net, processor, cfg)
    }

    pub fn with_policy(
        addr: &str,
        net: ReinboT,
        processor: Processor,
        cfg: ServeConfig,
    ) -> Result<Self, ServeError> {
        let keys = cfg
            .keys
            .clone()
            .unwrap_or_else(|| default_keys(net.config()));
        if keys.cameras.len() != net.config().cameras.len() {
            return Err(ServeError::Load(format!(
                "{} camera keys for a model with {} cameras",
                keys.cameras.len(),
                net.config().cameras.len()
            )));
        }
        let m = net.config();
        let g = processor.embodiment.gripper;
        let mut metadata = vec![
            ("policy".into(), "reinbot".into()),
            ("variant".into(), processor.variant.name().into()),
            ("preset".into(), m.preset.name().into()),
            ("action_dim".into(), (processor.action_dim() as u64).into()),
            (
                "state_dim".into(),
                (processor.embodiment.state_dim as u64).into(),
            ),
            (
                "gripper".into(),
                Value::Map(vec![
                    ("action_index".into(), (g.action.index as u64).into()),
                    ("action_open".into(), (g.action.open as f64).into()),
                    ("action_closed".into(), (g.action.closed as f64).into()),
                    ("kind".into(), g.action.kind.name().into()),
                ]),
            ),
            ("action_horizon".into(), (m.embodiment.chunk as u64).into()),
            ("history".into(), (m.backbone.history as u64).into()),
            (
                "image_keys".into(),
                Value::Array(keys.cameras.iter().map(|k| k.as_str().into()).collect()),
            ),
            (
                "image_sizes".into(),
                Value::Array(
                    m.cameras
                        .iter()
                        .map(|c| {
                            Value::Array(vec![
                                (c.size[0] as u64).into(),
                                (c.size[1] as u64).into(),
                                3u64.into(),
                            ])
                        })
                        .collect(),
                ),
            ),
            ("state_key".into(), keys.state.as_str().into()),
            ("prompt_key".into(), keys.prompt.as_str().into()),
        ];
        if let Some(d) = m.embodiment.scene_dim {
            metadata.push(("scene_key".into(), keys.scene.as_str().into()));
            metadata.push(("scene_dim".into(), (d as u64).into()));
        }
        let metadata = Value::Map(metadata);
        let listener =
            TcpListener::bind(addr).map_err(|e| ServeError::Io(format!("bind {addr}: {e}")))?;
        Ok(Self {
            listener,
            shared: Arc::new(Shared {
                device: net
                    .devices()
                    .into_iter()
                    .next()
                    .unwrap_or_else(Device::flex),
                net,
                processor,
                keys,
                cfg,
                metadata: pack(&metadata),
            }),
        })
    }

    pub fn net(&self) -> &ReinboT {
        &self.shared.net
    }

    pub fn local_addr(&self) -> SocketAddr {
        self.listener.local_addr().expect("bound")
    }

    /// Serves until `stop` is set; then stops accepting and returns.
    pub fn run(self, stop: Arc<AtomicBool>) -> Result<(), ServeError> {
        self.listener
            .set_nonblocking(true)
            .map_err(|e| ServeError::Io(e.to_string()))?;
        let mut next_id = 0u64;
        while !stop.load(Ordering::SeqCst) {
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    let shared = self.shared.clone();
                    next_id += 1;
                    let id = next_id;
                    std::thread::spawn(move || {
                        let _ = stream.set_nonblocking(false);
                        if let Err(e) = handle(stream, &shared) {
                            tracing::debug!("client {id} ({peer}): {e}");
                        }
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => tracing::warn!("accept: {e}"),
            }
        }
        Ok(())
    }
}

/// Answers `GET /healthz` without a websocket upgrade; true when it did.
fn health_check(stream: &mut TcpStream) -> std::io::Result<bool> {
    let mut head = [0u8; 32];
    let n = stream.peek(&mut head)?;
    if !head[..n].starts_with(b"GET /healthz") {
        return Ok(false);
    }
    let mut buf = [0u8; 4096];
    let _ = stream.read(&mut buf)?;
    stream.write_all(b"HTTP/1.1 200 OK\r\nContent-Type: text/plain\r\nContent-Length: 3\r\nConnection: close\r\n\r\nOK\n")?;
    Ok(true)
}

fn fail(ws: &mut WebSocket<TcpStream>, message: String) {
    let _ = ws.send(Message::Text(message.into()));
    let _ = ws.close(Some(CloseFrame {
        code: CloseCode::Error,
        reason: "Internal server error".into(),
    }));
    let _ = ws.flush();
}

fn handle(mut stream: TcpStream, shared: &Shared) -> Result<(), String> {
    if health_check(&mut stream).map_err(|e| e.to_string())? {
        return Ok(());
    }
    let api_key = shared.cfg.api_key.clone();
    let check = move |req: &Request, resp: Response| -> Result<Response, ErrorResponse> {
        if let Some(key) = &api_key {
            let ok = req
                .headers()
                .get("authorization")
                .and_then(|v| v.to_str().ok())
                .is_some_and(|v| v == format!("Api-Key {key}"));
            if !ok {
                let mut e = ErrorResponse::new(Some("missing or wrong API key".into()));
                *e.status_mut() = tungstenite::http::StatusCode::UNAUTHORIZED;
                return Err(e);
            }
        }
        Ok(resp)
    };
    let config = WebSocketConfig::default()
        .max_message_size(Some(shared.cfg.max_message_bytes))
        .max_frame_size(Some(shared.cfg.max_message_bytes));
    let mut ws = tungstenite::accept_hdr_with_config(stream, check, Some(config))
        .map_err(|e| e.to_string())?;
    ws.send(Message::Binary(shared.metadata.clone().into()))
        .map_err(|e| e.to_string())?;
    let mut policy = NetworkPolicy::new(
        shared.net.clone(),
        shared.processor.clone(),
        1,
        ChunkExecution::First,
        shared.device.clone(),
    );
    let mut prompt: Option<String> = None;
    loop {
        match ws.read() {
            Ok(Message::Binary(bytes)) => match respond(&bytes, shared, &mut policy, &mut prompt) {
                Ok(reply) => ws
                    .send(Message::Binary(reply.into()))
                    .map_err(|e| e.to_string())?,
                Err(e) => {
                    fail(&mut ws, e.clone());
                    return Err(e);
                }
            },
            Ok(Message::Text(_)) => {
                let e = "expected a binary msgpack message, got text".to_string();
                fail(&mut ws, e.clone());
                return Err(e);
            }
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Capacity(c)) => {
                let e = format!(
                    "message refused: {c} (the limit is {} bytes)",
                    shared.cfg.max_message_bytes
                );
                fail(&mut ws, e.clone());
                return Err(e);
            }
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// One request → the reply bytes, or an error message for the client.
fn respond(
    bytes: &[u8],
    shared: &Shared,
    policy: &mut NetworkPolicy,
    prompt: &mut Option<String>,
) -> Result<Vec<u8>, String> {
    let start = Instant::now();
    let obs = decode_request(bytes, &shared.keys, shared.net.config())?;
    if obs.reset || prompt.as_deref() != Some(obs.prompt.as_str()) {
        policy.reset_slot(0, &obs.prompt);
        *prompt = Some(obs.prompt.clone());
    }
    let refs: Vec<&Image> = obs.images.iter().collect();
    policy
        .observe(&[0], &[refs], &[&obs.state], &[&obs.scene])
        .map_err(|e| e.to_string())?;
    let chunk = policy.plan(&[0]).map_err(|e| e.to_string())?.remove(0);
    let dim = shared.processor.action_dim();
    let flat: Vec<f32> = chunk
        .iter()
        .flat_map(|a| a[..dim].iter().copied())
        .collect();
    let infer_ms = start.elapsed().as_secs_f64() * 1e3;
    let reply = Value::Map(vec![
        ("actions".into(), encode_f32(&flat, &[chunk.len(), dim])),
        (
            "policy_timing".into(),
            Value::Map(vec![("infer_ms".into(), infer_ms.into())]),
        ),
        (
            "server_timing".into(),
            Value::Map(vec![("infer_ms".into(), infer_ms.into())]),
        ),
    ]);
    Ok(pack(&reply))
}
