//! Round-trip latency on loopback through the websocket protocol, against the same policy
//! called in-process (the baseline), for 1 and several concurrent clients.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::prelude::*;
use reinbot_core::{ChunkExecution, Image};
use reinbot_model::ModelConfig;
use reinbot_model::NetworkPolicy;
use rmpv::Value;
use serde::Serialize;
use tungstenite::Message;

use crate::numpy::{encode_f32, encode_u8, pack};
use crate::{ServeConfig, ServeError, Server};

#[derive(Debug, Clone, Serialize)]
pub struct LatencyBench {
    pub preset: reinbot_core::Preset,
    pub clients: usize,
    pub requests_per_client: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// The same observe + plan called in-process, one client: median ms.
    pub in_process_p50_ms: f64,
    pub p50_over_in_process: f64,
}

/// The `q` quantile of `v` (sorted in place; NaN when empty).
pub(crate) fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Measures `requests` round trips per client with `clients` clients at once.
pub fn bench_latency(
    preset: reinbot_core::Preset,
    clients: usize,
    requests: usize,
) -> Result<LatencyBench, ServeError> {
    let model = ModelConfig::for_preset(preset);
    let device = Device::flex();
    let net = model.init(&device)?;
    let processor = model.identity_processor();
    let keys = crate::default_keys(&model);
    let request = {
        let mut m: Vec<(Value, Value)> = model
            .cameras
            .iter()
            .zip(&keys.cameras)
            .map(|(c, k)| {
                (
                    k.as_str().into(),
                    encode_u8(
                        &vec![100u8; c.size[0] * c.size[1] * 3],
                        &[c.size[0], c.size[1], 3],
                    ),
                )
            })
            .collect();
        m.push((keys.state.as_str().into(), encode_f32(&[0.1; 12], &[12])));
        m.push((keys.prompt.as_str().into(), "open the drawer".into()));
        pack(&Value::Map(m))
    };
    // Baseline: the same work without the network.
    let mut policy = NetworkPolicy::new(
        net.clone(),
        processor.clone(),
        1,
        ChunkExecution::First,
        device.clone(),
    );
    policy.reset_slot(0, "open the drawer");
    let images: Vec<Image> = model
        .cameras
        .iter()
        .map(|c| Image {
            width: c.size[1] as u32,
            height: c.size[0] as u32,
            data: vec![100u8; c.size[0] * c.size[1] * 3],
        })
        .collect();
    let mut direct = Vec::new();
    for _ in 0..requests.max(3) {
        let t = Instant::now();
        let refs: Vec<&Image> = images.iter().collect();
        policy
            .observe(&[0], &[refs], &[&[0.1f32; 12]], &[])
            .map_err(|e| ServeError::Io(e.to_string()))?;
        let _ = policy
            .plan(&[0])
            .map_err(|e| ServeError::Io(e.to_string()))?;
        direct.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let in_process = percentile(&mut direct, 0.5);

    let server = Server::with_policy("127.0.0.1:0", net, processor, ServeConfig::default())?;
    let addr = server.local_addr().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || server.run(s));
    let results: Vec<Result<Vec<f64>, String>> = std::thread::scope(|scope| {
        let hs: Vec<_> = (0..clients)
            .map(|_| {
                let addr = addr.clone();
                let request = request.clone();
                scope.spawn(move || -> Result<Vec<f64>, String> {
                    let (mut ws, _) =
                        tungstenite::connect(format!("ws://{addr}")).map_err(|e| e.to_string())?;
                    ws.read().map_err(|e| e.to_string())?; // metadata
                    let mut rtts = Vec::new();
                    for i in 0..requests + 1 {
                        let t = Instant::now();
                        ws.send(Message::Binary(request.clone().into()))
                            .map_err(|e| e.to_string())?;
                        match ws.read().map_err(|e| e.to_string())? {
                            Message::Binary(_) => {}
                            other => return Err(format!("unexpected reply {other:?}")),
                        }
                        if i > 0 {
                            rtts.push(t.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                    Ok(rtts)
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().expect("client thread"))
            .collect()
    });
    stop.store(true, Ordering::SeqCst);
    let _ = handle.join();
    let mut all = Vec::new();
    for r in results {
        all.extend(r.map_err(ServeError::Io)?);
    }
    let p50 = percentile(&mut all, 0.5);
    let p99 = percentile(&mut all, 0.99);
    Ok(LatencyBench {
        preset,
        clients,
        requests_per_client: requests,
        p50_ms: p50,
        p99_ms: p99,
        in_process_p50_ms: in_process,
        p50_over_in_process: p50 / in_process,
    })
}
