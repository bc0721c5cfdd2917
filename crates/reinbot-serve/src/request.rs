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
    /// The scene state (empty when the model has no scene-state token).
    pub scene: Vec<f32>,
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
        images.push(decode_image(v, key)?);
    }
    let state = decode_array(
        field(&obs, &keys.state).ok_or_else(|| format!("missing key `{}`", keys.state))?,
        &keys.state,
    )?;
    if state.values.iter().any(|v| !v.is_finite()) {
        return Err(format!("`{}` holds a non-finite value", keys.state));
    }
    let scene = match model.embodiment.scene_dim {
        None => Vec::new(),
        Some(d) => {
            let key = &keys.scene;
            let a = decode_array(
                field(&obs, key).ok_or_else(|| {
                    format!("missing key `{key}` (the model reads a scene state of {d} values)")
                })?,
                key,
            )?;
            if a.values.len() != d {
                return Err(format!(
                    "`{key}` has {} values; the model reads {d}",
                    a.values.len()
                ));
            }
            if a.values.iter().any(|v| !v.is_finite()) {
                return Err(format!("`{key}` holds a non-finite value"));
            }
            a.values
        }
    };
    let prompt = match field(&obs, &keys.prompt) {
        Some(Value::String(s)) => s.as_str().unwrap_or("").to_string(),
        Some(_) => return Err(format!("`{}` must be a string", keys.prompt)),
        None => String::new(),
    };
    Ok(Observation {
        images,
        state: state.values,
        scene,
        prompt,
        reset: matches!(field(&obs, "reset"), Some(Value::Boolean(true))),
    })
}

/// A camera frame of `[h, w, 3]` (or `[3, h, w]`), u8 or float in [0, 1], as RGB bytes.
/// A camera frame as the robot sends it: `[h, w, 3]` or `[3, h, w]`, at the camera's own size
/// (the policy fits it to the network's input, as training did).
fn decode_image(v: &Value, key: &str) -> Result<Image, String> {
    let a = decode_array(v, key)?;
    let (hwc, h, w) = match a.shape.as_slice() {
        &[h, w, 3] if h > 0 && w > 0 => (true, h, w),
        &[3, h, w] if h > 0 && w > 0 => (false, h, w),
        shape => {
            return Err(format!(
                "`{key}` has shape {shape:?}; expected an RGB frame [height, width, 3] (or [3, height, width])"
            ));
        }
    };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::default_keys;
    use crate::numpy::{encode_f32, pack};

    fn request(scene: Option<&[f32]>) -> Vec<u8> {
        let mut map = vec![
            ("observation/state".into(), encode_f32(&[0.0; 15], &[15])),
            ("prompt".into(), Value::from("open the drawer")),
        ];
        if let Some(s) = scene {
            map.push((
                "observation/environment_state".into(),
                encode_f32(s, &[s.len()]),
            ));
        }
        pack(&Value::Map(map))
    }

    #[test]
    fn the_scene_state_is_read_and_checked_only_for_a_model_that_has_the_token() {
        let mut model = ModelConfig::for_preset(reinbot_core::Preset::Tiny);
        model.cameras.clear();
        model.image_decoder = None;
        let keys = default_keys(&model);
        // Without the token the field is ignored, present or not.
        let obs = decode_request(&request(Some(&[1.0; 3])), &keys, &model).unwrap();
        assert!(obs.scene.is_empty());
        model.embodiment.scene_dim = Some(24);
        let obs = decode_request(&request(Some(&[0.5; 24])), &keys, &model).unwrap();
        assert_eq!(obs.scene, vec![0.5; 24]);
        let missing = decode_request(&request(None), &keys, &model).unwrap_err();
        assert!(
            missing.contains("observation/environment_state"),
            "{missing}"
        );
        let short = decode_request(&request(Some(&[0.5; 23])), &keys, &model).unwrap_err();
        assert!(
            short.contains("23 values") && short.contains("24"),
            "{short}"
        );
        let mut bad = [0.5f32; 24];
        bad[3] = f32::NAN;
        let nan = decode_request(&request(Some(&bad)), &keys, &model).unwrap_err();
        assert!(nan.contains("non-finite"), "{nan}");
    }

    #[test]
    fn frames_arrive_at_the_cameras_own_size_and_other_shapes_are_refused() {
        let model = ModelConfig::for_preset(reinbot_core::Preset::Tiny);
        let mut keys = default_keys(&model);
        keys.cameras.truncate(1);
        let mut model = model;
        model.cameras.truncate(1);
        let frame = |shape: &[usize]| {
            let n: usize = shape.iter().product();
            pack(&Value::Map(vec![
                ("observation/state".into(), encode_f32(&[0.0; 15], &[15])),
                (
                    keys.cameras[0].as_str().into(),
                    encode_f32(&vec![0.5; n], shape),
                ),
            ]))
        };
        let obs = decode_request(&frame(&[84, 60, 3]), &keys, &model).unwrap();
        assert_eq!((obs.images[0].width, obs.images[0].height), (60, 84));
        let obs = decode_request(&frame(&[3, 20, 30]), &keys, &model).unwrap();
        assert_eq!((obs.images[0].width, obs.images[0].height), (30, 20));
        let bad = decode_request(&frame(&[84, 84]), &keys, &model).unwrap_err();
        assert!(bad.contains("[height, width, 3]"), "{bad}");
    }
}
