//! The server over a real websocket on loopback: valid requests get action chunks of the
//! right shape; garbage, a wrong dtype, a missing key and a 100 MB message each get an error
//! while another client keeps getting answers; `/healthz`; the API key.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use burn::prelude::*;
use reinbot_model::ModelConfig;
use reinbot_serve::numpy::{decode_array, encode_f32, encode_u8, field, pack, unpack};
use reinbot_serve::{ServeConfig, Server};
use rmpv::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket, stream::MaybeTlsStream};

type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

fn start(cfg: ServeConfig) -> (String, Arc<AtomicBool>) {
    let model = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    let net = model.init(&device).unwrap();
    let processor = model.identity_processor();
    let server = Server::with_policy("127.0.0.1:0", net, processor, cfg).unwrap();
    let addr = server.local_addr().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    std::thread::spawn(move || server.run(s).unwrap());
    (addr, stop)
}

fn connect(addr: &str) -> Ws {
    let (mut ws, _) = tungstenite::connect(format!("ws://{addr}")).unwrap();
    let meta = match ws.read().unwrap() {
        Message::Binary(b) => unpack(&b).unwrap(),
        other => panic!("expected metadata, got {other:?}"),
    };
    assert_eq!(field(&meta, "action_dim").and_then(|v| v.as_u64()), Some(5));
    ws
}

fn request(prompt: &str) -> Value {
    Value::Map(vec![
        (
            "observation/image".into(),
            encode_u8(&vec![120u8; 96 * 96 * 3], &[96, 96, 3]),
        ),
        (
            "observation/wrist_image".into(),
            encode_u8(&vec![60u8; 64 * 64 * 3], &[64, 64, 3]),
        ),
        ("observation/state".into(), encode_f32(&[0.1; 12], &[12])),
        ("prompt".into(), prompt.into()),
    ])
}

fn ask(ws: &mut Ws, msg: Vec<u8>) -> Result<Value, String> {
    ws.send(Message::Binary(msg.into()))
        .map_err(|e| e.to_string())?;
    match ws.read().map_err(|e| e.to_string())? {
        Message::Binary(b) => Ok(unpack(&b).unwrap()),
        Message::Text(t) => Err(t.to_string()),
        other => Err(format!("{other:?}")),
    }
}

fn actions(v: &Value) -> Vec<usize> {
    decode_array(field(v, "actions").unwrap(), "actions")
        .unwrap()
        .shape
}

#[test]
fn valid_requests_get_chunks_and_bad_ones_errors_without_hurting_others() {
    let (addr, stop) = start(ServeConfig::default());
    let mut good = connect(&addr);
    let r = ask(&mut good, pack(&request("open the drawer"))).unwrap();
    assert_eq!(actions(&r), vec![3, 5], "tiny preset: chunk 3 × action 5");
    assert!(field(&r, "policy_timing").is_some());

    let mut bad = connect(&addr);
    let e = ask(&mut bad, b"\xc1\xc1 definitely not msgpack".to_vec()).unwrap_err();
    assert!(e.contains("msgpack"), "{e}");
    assert!(ask(&mut good, pack(&request("open the drawer"))).is_ok());

    let mut bad = connect(&addr);
    let mut req = request("x");
    if let Value::Map(m) = &mut req {
        m[2].1 = {
            let mut s = encode_f32(&[0.0; 12], &[12]);
            if let Value::Map(f) = &mut s {
                f[2].1 = "<c8".into();
            }
            s
        };
    }
    let e = ask(&mut bad, pack(&req)).unwrap_err();
    assert!(e.contains("observation/state") && e.contains("<c8"), "{e}");
    assert!(ask(&mut good, pack(&request("open the drawer"))).is_ok());

    let mut bad = connect(&addr);
    let mut req = request("x");
    if let Value::Map(m) = &mut req {
        m.remove(1);
    }
    let e = ask(&mut bad, pack(&req)).unwrap_err();
    assert!(e.contains("observation/wrist_image"), "{e}");

    // 100 MB: refused before it is read whole; the sender sees an error either way.
    let mut big = connect(&addr);
    let huge = Value::Map(vec![(
        "observation/image".into(),
        Value::Binary(vec![0u8; 100 << 20]),
    )]);
    match ask(&mut big, pack(&huge)) {
        Ok(v) => panic!("a 100 MB message was answered: {v:?}"),
        Err(e) => assert!(!e.is_empty()),
    }
    let r = ask(&mut good, pack(&request("open the drawer"))).unwrap();
    assert_eq!(actions(&r), vec![3, 5]);

    // Several clients at once, each with its own history.
    let handles: Vec<_> = (0..4)
        .map(|i| {
            let addr = addr.clone();
            std::thread::spawn(move || {
                let mut ws = connect(&addr);
                for _ in 0..3 {
                    assert_eq!(
                        actions(&ask(&mut ws, pack(&request(&format!("task {i}")))).unwrap()),
                        vec![3, 5]
                    );
                }
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }

    let mut raw = TcpStream::connect(&addr).unwrap();
    raw.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    let mut text = String::new();
    raw.read_to_string(&mut text).unwrap();
    assert!(
        text.starts_with("HTTP/1.1 200") && text.ends_with("OK\n"),
        "{text}"
    );
    stop.store(true, Ordering::SeqCst);
}

#[test]
fn an_api_key_is_required_when_set() {
    let (addr, stop) = start(ServeConfig {
        api_key: Some("s3cret".into()),
        ..Default::default()
    });
    assert!(tungstenite::connect(format!("ws://{addr}")).is_err());
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut()
        .insert("authorization", "Api-Key s3cret".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(req).unwrap();
    assert!(matches!(ws.read().unwrap(), Message::Binary(_)));
    stop.store(true, Ordering::SeqCst);
}

#[test]
fn a_soak_of_valid_and_malformed_requests_answers_every_valid_one() {
    // CI-sized: the full soak (8 × 2000) is `reinbot-lab bench soak`.
    let r = reinbot_serve::soak::soak(reinbot_model::Preset::Tiny, 3, 60, 3).unwrap();
    assert_eq!(r.wrong_replies, 0, "{r:?}");
    assert_eq!(r.valid_answered, r.valid_sent);
    assert_eq!(r.malformed_refused, r.malformed_sent);
    assert!(r.malformed_sent > 20 && r.valid_sent > 100, "{r:?}");
}
