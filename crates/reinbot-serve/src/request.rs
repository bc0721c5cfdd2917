//! A client's request decoded into what the policy reads, or the message the client gets back.
//! Every field of a request comes from the network, so nothing here trusts a shape, a length or
//! a type that it has not checked against the model.

use reinbot_core::Image;
use reinbot_model::ModelConfig;
use rmpv::Value;

use crate::KeyMap;
use crate::numpy::{decode_array, field, unpack};

/// One control step's observation, as the model expects it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// One frame per model camera, in model camera order.
    pub images: Vec<Image>,
    pub state: Vec<f32>,
    pub prompt: String,
    /// The client asked for a new episode.
    pub reset: bool,
}

/// Decodes one msgpack-numpy request for `model` with request keys `keys` (the server's own
/// path for every message).
pub fn decode_request(
    bytes: &[u8],
    keys: &KeyMap,
    model: &ModelConfig,
) -> Result<Observation, String> {
    let obs = unpack(bytes)?;
    if !matches!(obs, Value::Map(_)) {
        return Err("the request must be a msgpack map of observations".into());
    }
    let mut images = Vec::new();
    for (c, key) in keys.cameras.iter().enumerate() {
        let camera = model
            .cameras
            .get(c)
            .ok_or_else(|| format!("request key `{key}` names camera {c}; the model has fewer"))?;
        let v = field(&obs, key)
            .ok_or_else(|| format!("missing key `{key}` (camera {})", camera.key))?;
        images.push(decode_image(v, key, camera.size)?);
    }
    let state = decode_array(
        field(&obs, &keys.state).ok_or_else(|| format!("missing key `{}`", keys.state))?,
        &keys.state,
    )?;
    if state.values.iter().any(|v| !v.is_finite()) {
        return Err(format!("`{}` holds a non-finite value", keys.state));
    }
    let prompt = match field(&obs, &keys.prompt) {
        Some(Value::String(s)) => s.as_str().unwrap_or("").to_string(),
        Some(_) => return Err(format!("`{}` must be a string", keys.prompt)),
        None => String::new(),
    };
    Ok(Observation {
        images,
        state: state.values,
        prompt,
        reset: matches!(field(&obs, "reset"), Some(Value::Boolean(true))),
    })
}

/// A camera frame of `[h, w, 3]` (or `[3, h, w]`), u8 or float in [0, 1], as RGB bytes.
fn decode_image(v: &Value, key: &str, [h, w]: [usize; 2]) -> Result<Image, String> {
    let a = decode_array(v, key)?;
    let hwc = a.shape == [h, w, 3];
    let chw = a.shape == [3, h, w];
    if !hwc && !chw {
        return Err(format!(
            "`{key}` has shape {:?}; the model expects [{h}, {w}, 3] (or [3, {h}, {w}])",
            a.shape
        ));
    }
    let scale = if a.dtype.ends_with("u1") { 1.0 } else { 255.0 };
    let mut data = vec![0u8; h * w * 3];
    for y in 0..h {
        for x in 0..w {
            for ch in 0..3 {
                let v = if hwc {
                    a.values[(y * w + x) * 3 + ch]
                } else {
                    a.values[(ch * h + y) * w + x]
                };
                data[(y * w + x) * 3 + ch] = (v * scale).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Ok(Image {
        width: w as u32,
        height: h as u32,
        data,
    })
}
