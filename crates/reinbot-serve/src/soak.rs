//! A soak on loopback: several clients at once, each sending a fixed number of requests of
//! which a seeded share is malformed in one of the ways a broken client or a hostile peer
//! sends (garbage, truncated msgpack, wrong dtype, wrong shape, a missing camera, NaN state,
//! an absurd declared length). Each valid request must get its action chunk; each malformed
//! one an error, after which that client reconnects as a real one would. Reports the valid
//! requests' latency and the process's resident memory before and after.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::prelude::*;
use reinbot_model::ModelConfig;
use rmpv::Value;
use serde::Serialize;
use tungstenite::Message;

use crate::bench::percentile;
use crate::numpy::{encode_f32, encode_u8, pack};
use crate::{ServeConfig, ServeError, Server};

/// What [`soak`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub preset: reinbot_core::Preset,
    pub clients: usize,
    pub requests_per_client: usize,
    pub valid_sent: usize,
    pub valid_answered: usize,
    pub malformed_sent: usize,
    pub malformed_refused: usize,
    /// Requests whose reply was not what it should be (an error to a valid request, an
    /// answer to a malformed one, a lost connection): 0 when the server holds.
    pub wrong_replies: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub p99_over_p50: f64,
    /// Resident memory of this process (server and clients) after a warm-up, after the first
    /// half of the requests and at the end.
    pub rss_start_mb: f64,
    pub rss_mid_mb: f64,
    pub rss_end_mb: f64,
    pub seconds: f64,
}

/// The malformed messages, one per kind, for `model` with the default request keys.
fn malformed(model: &ModelConfig, valid: &Value) -> Vec<Vec<u8>> {
    let with = |key: &str, v: Value| {
        let Value::Map(mut m) = valid.clone() else {
            unreachable!("requests are maps")
        };
        match m.iter_mut().find(|(k, _)| k.as_str() == Some(key)) {
            Some(entry) => entry.1 = v,
            None => m.push((key.into(), v)),
        }
        pack(&Value::Map(m))
    };
    let keys = crate::default_keys(model);
    let camera = keys
        .cameras
        .first()
        .cloned()
        .unwrap_or_else(|| keys.state.clone());
    let good = pack(valid);
    let mut dtype = encode_f32(&[0.0; 12], &[12]);
    if let Value::Map(f) = &mut dtype {
        f[2].1 = "<c8".into();
    }
    vec![
        b"\xc1\xc1 not msgpack at all".to_vec(),
        good[..good.len() / 2].to_vec(),
        with(&keys.state, dtype),
        with(&keys.state, encode_f32(&[f32::NAN; 12], &[12])),
        // Frames of any size are fitted to the network; four channels are no RGB frame.
        with(&camera, encode_u8(&[7; 16], &[2, 2, 4])),
        // {"x": bin32 of a claimed 4 GB}, with 3 bytes behind the claim.
        vec![0x81, 0xa1, b'x', 0xc6, 0xff, 0xff, 0xff, 0xff, 1, 2, 3],
        pack(&Value::Map(vec![(
            "prompt".into(),
            "no observation".into(),
        )])),
    ]
}

fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// What one client saw.
#[derive(Default)]
struct ClientLog {
    valid_sent: usize,
    valid_answered: usize,
    malformed_sent: usize,
    malformed_refused: usize,
    wrong: usize,
    latencies_ms: Vec<f64>,
}

type Ws = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>;

fn connect(addr: &str) -> Result<Ws, String> {
    let (mut ws, _) = tungstenite::connect(format!("ws://{addr}")).map_err(|e| e.to_string())?;
    ws.read().map_err(|e| e.to_string())?; // metadata
    Ok(ws)
}

/// One client's run: request `i` is malformed when the seeded draw says so (one in
/// `malformed_every`), cycling through the kinds.
fn client(
    addr: &str,
    id: usize,
    requests: usize,
    malformed_every: usize,
    valid: &[u8],
    bad: &[Vec<u8>],
    chunk_len: usize,
) -> Result<ClientLog, String> {
    let mut log = ClientLog::default();
    let mut ws = connect(addr)?;
    // splitmix64: a seeded, dependency-free draw per (client, request).
    let draw = |i: usize| {
        let mut z = (id as u64) << 32 ^ i as u64 ^ 0x9e37_79b9_7f4a_7c15;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    for i in 0..requests {
        let r = draw(i);
        let is_bad = malformed_every > 0 && r % malformed_every as u64 == 0;
        let msg = if is_bad {
            &bad[(r / malformed_every as u64) as usize % bad.len()]
        } else {
            valid
        };
        let t = Instant::now();
        let sent = ws.send(Message::Binary(msg.to_vec().into()));
        let reply = sent
            .map_err(|e| e.to_string())
            .and_then(|_| ws.read().map_err(|e| e.to_string()));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if is_bad {
            log.malformed_sent += 1;
            match reply {
                Ok(Message::Text(_)) | Err(_) => log.malformed_refused += 1,
                Ok(_) => log.wrong += 1,
            }
            // The server closes a connection after an error; a real client reconnects.
            ws = connect(addr)?;
        } else {
            log.valid_sent += 1;
            match reply {
                Ok(Message::Binary(b)) if chunk_of(&b) == Some(chunk_len) => {
                    log.valid_answered += 1;
                    log.latencies_ms.push(ms);
                }
                _ => {
                    log.wrong += 1;
                    ws = connect(addr)?;
                }
            }
        }
    }
    Ok(log)
}

/// The number of actions in a reply, if it is one.
fn chunk_of(bytes: &[u8]) -> Option<usize> {
    let v = crate::numpy::unpack(bytes).ok()?;
    let a = crate::numpy::decode_array(crate::numpy::field(&v, "actions")?, "actions").ok()?;
    a.shape.first().copied()
}

/// Runs the soak: `clients` at once, `requests` each, one in `malformed_every` malformed.
pub fn soak(
    preset: reinbot_core::Preset,
    clients: usize,
    requests: usize,
    malformed_every: usize,
) -> Result<SoakReport, ServeError> {
    let model = ModelConfig::for_preset(preset);
    let net = model.init(&Device::flex())?;
    let processor = model.identity_processor();
    let keys = crate::default_keys(&model);
    let mut fields: Vec<(Value, Value)> = model
        .cameras
        .iter()
        .zip(&keys.cameras)
        .map(|(c, k)| {
            let [h, w] = c.size;
            (
                k.as_str().into(),
                encode_u8(&vec![100u8; h * w * 3], &[h, w, 3]),
            )
        })
        .collect();
    fields.push((keys.state.as_str().into(), encode_f32(&[0.1; 12], &[12])));
    fields.push((keys.prompt.as_str().into(), "open the drawer".into()));
    let valid_value = Value::Map(fields);
    let valid = pack(&valid_value);
    let bad = malformed(&model, &valid_value);

    let server = Server::with_policy("127.0.0.1:0", net, processor, ServeConfig::default())?;
    let addr = server.local_addr().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || server.run(s));
    // Warm-up: every client's first requests allocate what later ones reuse.
    let warm = client(
        &addr,
        usize::MAX,
        20,
        0,
        &valid,
        &bad,
        model.embodiment.chunk,
    )
    .map_err(ServeError::Io)?;
    if warm.valid_answered != 20 {
        return Err(ServeError::Io(
            "the warm-up requests were not answered".into(),
        ));
    }
    let rss_start_mb = rss_mb();
    let start = Instant::now();
    // Two halves, so that growth from the first connections of every client (thread stacks,
    // buffers) is told from growth that goes on: memory is flat when the second half adds
    // nothing.
    let half = |second: bool| -> Vec<Result<ClientLog, String>> {
        let n = if second {
            requests - requests / 2
        } else {
            requests / 2
        };
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..clients)
                .map(|id| {
                    let (addr, valid, bad) = (&addr, &valid, &bad);
                    let chunk = model.embodiment.chunk;
                    let id = id + second as usize * clients;
                    scope.spawn(move || client(addr, id, n, malformed_every, valid, bad, chunk))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err("a client thread panicked".into()))
                })
                .collect()
        })
    };
    let mut logs = half(false);
    let rss_mid_mb = rss_mb();
    logs.extend(half(true));
    let seconds = start.elapsed().as_secs_f64();
    let rss_end_mb = rss_mb();
    stop.store(true, Ordering::SeqCst);
    let _ = handle.join();
    let mut total = ClientLog::default();
    for log in logs {
        let log = log.map_err(ServeError::Io)?;
        total.valid_sent += log.valid_sent;
        total.valid_answered += log.valid_answered;
        total.malformed_sent += log.malformed_sent;
        total.malformed_refused += log.malformed_refused;
        total.wrong += log.wrong;
        total.latencies_ms.extend(log.latencies_ms);
    }
    let p50 = percentile(&mut total.latencies_ms, 0.5);
    let p99 = percentile(&mut total.latencies_ms, 0.99);
    Ok(SoakReport {
        preset,
        clients,
        requests_per_client: requests,
        valid_sent: total.valid_sent,
        valid_answered: total.valid_answered,
        malformed_sent: total.malformed_sent,
        malformed_refused: total.malformed_refused,
        wrong_replies: total.wrong,
        p50_ms: p50,
        p99_ms: p99,
        p99_over_p50: p99 / p50,
        rss_start_mb,
        rss_mid_mb,
        rss_end_mb,
        seconds,
    })
}
