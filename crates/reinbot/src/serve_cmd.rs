//! `reinbot serve`: a trained policy behind the openpi websocket protocol.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Result, bail};
use clap::Args;
use reinbot_serve::{ServeConfig, Server};

#[derive(Args)]
pub struct ServeArgs {
    /// A run or model directory.
    #[arg(long)]
    checkpoint: PathBuf,
    #[arg(long, default_value = "0.0.0.0")]
    host: String,
    #[arg(long, default_value_t = 8000)]
    port: u16,
    /// Request key of each model camera, in model order [default: observation/image, observation/wrist_image].
    #[arg(long, value_delimiter = ',')]
    image_keys: Vec<String>,
    #[arg(long, default_value = "observation/state")]
    state_key: String,
    #[arg(long, default_value = "prompt")]
    prompt_key: String,
    /// Request key of the scene state (read only by a model trained with `--scene-state`).
    #[arg(long, default_value = "observation/environment_state")]
    scene_key: String,
    /// Largest accepted message (MB).
    #[arg(long, default_value_t = 16)]
    max_message_mb: usize,
    /// Require `Authorization: Api-Key <KEY>` (also from $REINBOT_API_KEY).
    #[arg(long, env = "REINBOT_API_KEY")]
    api_key: Option<String>,
    /// Where the network acts: cpu, wgpu[:N], vulkan[:N] or cuda[:N] (`reinbot devices`).
    #[arg(long, default_value = "cpu")]
    device: reinbot_core::DeviceSpec,
}

pub fn run(args: ServeArgs) -> Result<()> {
    let addr = format!("{}:{}", args.host, args.port);
    let mut cfg = ServeConfig {
        max_message_bytes: args.max_message_mb << 20,
        api_key: args.api_key.clone(),
        keys: None,
        device: args.device,
    };
    let dir = reinbot_train::run::model_dir(&args.checkpoint)?;
    let mut keys = reinbot_serve::default_keys(&reinbot_model::checkpoint::load_config(&dir)?);
    if !args.image_keys.is_empty() {
        if args.image_keys.len() != keys.cameras.len() {
            bail!(
                "--image-keys gives {} keys; the model has {} cameras",
                args.image_keys.len(),
                keys.cameras.len()
            );
        }
        keys.cameras = args.image_keys.clone();
    }
    keys.state = args.state_key.clone();
    keys.prompt = args.prompt_key.clone();
    keys.scene = args.scene_key.clone();
    cfg.keys = Some(keys.clone());
    let server = Server::bind(&addr, &args.checkpoint, cfg)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))?;
    eprintln!(
        "serving {} on ws://{} (images {:?}, state `{}`, prompt `{}`, scene `{}` if the model reads it); GET /healthz; Ctrl-C stops",
        args.checkpoint.display(),
        server.local_addr(),
        keys.cameras,
        keys.state,
        keys.prompt,
        keys.scene
    );
    server.run(stop)?;
    eprintln!("stopped");
    Ok(())
}
