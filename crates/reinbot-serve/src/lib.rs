//! # reinbot-serve
//!
//! `reinbot serve`: a trained policy behind openpi's websocket + msgpack-numpy protocol
//! (docs/DESIGN.md §6), so a real robot or another simulator can use it with the PyPI
//! `openpi-client`.

pub mod bench;
pub mod numpy;
pub mod request;
pub mod server;
pub mod soak;

pub use server::{KeyMap, ServeConfig, Server, default_keys};

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("loading the policy: {0}")]
    Load(String),
    #[error("{0}")]
    Io(String),
    #[error(transparent)]
    Model(#[from] reinbot_model::ModelError),
}
