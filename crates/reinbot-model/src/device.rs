//! Opening the devices `--device` names, on the backends this build has: `cpu` is Burn's
//! `flex`; `wgpu`, `vulkan` and `cuda` are cargo features (`--features wgpu` and so on), and a
//! build without one says which feature to enable. `wgpu:N` is the N-th adapter that
//! [`list`] (and `reinbot devices`) shows for that backend.

use std::panic::{AssertUnwindSafe, catch_unwind};

use burn::tensor::Device;
use reinbot_core::{Backend, DeviceSpec, Devices};

use crate::ModelError;

/// The backends compiled into this build.
pub fn built() -> Vec<Backend> {
    Backend::ALL.into_iter().filter(|b| is_built(*b)).collect()
}

fn is_built(backend: Backend) -> bool {
    match backend {
        Backend::Cpu => true,
        Backend::Wgpu => cfg!(feature = "wgpu"),
        Backend::Vulkan => cfg!(feature = "vulkan"),
        Backend::Cuda => cfg!(feature = "cuda"),
    }
}

/// The plain (non-autodiff) device `spec` names, checked to exist on this machine.
pub fn open(spec: DeviceSpec) -> Result<Device, ModelError> {
    if spec.backend == Backend::Cpu {
        return Ok(Device::flex());
    }
    if !is_built(spec.backend) {
        return Err(device_error(
            spec,
            format!(
                "this reinbot was built without the `{b}` backend: rebuild it with \
                 `cargo build --release -p reinbot --features {b}` (the README's GPU section)",
                b = spec.backend.name()
            ),
        ));
    }
    let adapters = adapters(spec.backend).map_err(|m| device_error(spec, m))?;
    let index = spec.index.unwrap_or(0);
    let count = adapters.len();
    adapters.into_iter().nth(index).ok_or_else(|| {
        device_error(
            spec,
            if count == 0 {
                format!(
                    "this machine offers no {} adapter (`reinbot devices` lists what it has)",
                    spec.backend.name()
                )
            } else {
                format!(
                    "there are {count} {} adapters, numbered from 0 (`reinbot devices`)",
                    spec.backend.name()
                )
            },
        )
    })
}

/// Every device of `devices`, opened, in order.
pub fn open_all(devices: &Devices) -> Result<Vec<Device>, ModelError> {
    devices.all().iter().map(|d| open(*d)).collect()
}

/// One adapter a backend offers: its `--device` name and what it calls itself.
#[derive(Debug, Clone)]
pub struct Adapter {
    pub spec: DeviceSpec,
    pub name: String,
    /// What its kernels compile for (`spirv…`, `wgsl…`, `ptx_sm90`), where Burn reports it.
    pub target: Option<String>,
}

/// What each backend offers on this machine, or why it offers nothing.
pub fn list() -> Vec<(Backend, Result<Vec<Adapter>, String>)> {
    Backend::ALL
        .into_iter()
        .map(|backend| {
            let found = if backend == Backend::Cpu {
                Ok(vec![Adapter {
                    spec: DeviceSpec::CPU,
                    name: format!(
                        "Burn flex on {} threads",
                        std::thread::available_parallelism().map_or(1, |n| n.get())
                    ),
                    target: None,
                }])
            } else if !is_built(backend) {
                Err(format!(
                    "not built: `cargo build --release -p reinbot --features {}`",
                    backend.name()
                ))
            } else {
                adapters(backend).map(|devices| {
                    devices
                        .iter()
                        .enumerate()
                        .map(|(i, d)| describe(backend, i, d))
                        .collect()
                })
            };
            (backend, found)
        })
        .collect()
}

#[cfg(any(feature = "wgpu", feature = "cuda"))]
fn describe(backend: Backend, i: usize, device: &Device) -> Adapter {
    let identity = catch_unwind(AssertUnwindSafe(|| device.identity()))
        .ok()
        .flatten();
    Adapter {
        spec: DeviceSpec {
            backend,
            index: Some(i),
        },
        name: identity
            .as_ref()
            .map_or_else(|| format!("{device:?}"), |d| d.name.clone()),
        target: identity.map(|d| d.fingerprint),
    }
}

#[cfg(not(any(feature = "wgpu", feature = "cuda")))]
fn describe(backend: Backend, i: usize, device: &Device) -> Adapter {
    Adapter {
        spec: DeviceSpec {
            backend,
            index: Some(i),
        },
        name: format!("{device:?}"),
        target: None,
    }
}

/// The devices a built GPU backend enumerates; a backend whose driver is missing panics deep in
/// its runtime, which becomes the error here.
fn adapters(backend: Backend) -> Result<Vec<Device>, String> {
    let listed = catch_unwind(AssertUnwindSafe(|| enumerate(backend)));
    match listed {
        Ok(devices) => Ok(devices),
        Err(panic) => Err(format!(
            "its runtime failed to start: {} (is the driver installed? On Linux, Vulkan needs \
             a loader and an ICD: `apt install libvulkan1 mesa-vulkan-drivers`)",
            panic_text(&panic)
        )),
    }
}

#[allow(unused_variables)]
fn enumerate(backend: Backend) -> Vec<Device> {
    #[allow(unused_imports)]
    use burn::tensor::DeviceType;
    match backend {
        Backend::Cpu => vec![Device::flex()],
        #[cfg(feature = "wgpu")]
        Backend::Wgpu => Device::enumerate(DeviceType::Wgpu).into_vec(),
        #[cfg(feature = "vulkan")]
        Backend::Vulkan => Device::enumerate(DeviceType::Vulkan).into_vec(),
        #[cfg(feature = "cuda")]
        Backend::Cuda => Device::enumerate(DeviceType::Cuda).into_vec(),
        #[allow(unreachable_patterns)]
        _ => Vec::new(),
    }
}

fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "a panic without a message".into())
}

fn device_error(spec: DeviceSpec, message: String) -> ModelError {
    ModelError::Device {
        device: spec.to_string(),
        message,
    }
}

/// Whether `device` is Burn's CPU backend, where reinbot's host kernels and thread shards apply.
pub fn is_cpu(device: &Device) -> bool {
    device.clone().inner() == Device::flex()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_always_opens_and_a_backend_not_built_names_its_feature() {
        assert_eq!(open(DeviceSpec::CPU).unwrap(), Device::flex());
        assert!(is_cpu(&Device::flex().autodiff()));
        for backend in [Backend::Wgpu, Backend::Vulkan, Backend::Cuda] {
            if is_built(backend) {
                continue;
            }
            let spec = DeviceSpec {
                backend,
                index: None,
            };
            let e = open(spec).unwrap_err().to_string();
            assert!(
                e.contains(&format!("--features {}", backend.name())) && e.contains(backend.name()),
                "{e}"
            );
        }
        let listed = list();
        assert_eq!(listed.len(), Backend::ALL.len());
        assert!(matches!(&listed[0], (Backend::Cpu, Ok(a)) if a.len() == 1));
    }
}
