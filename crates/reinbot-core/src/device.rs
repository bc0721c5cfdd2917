//! Where the network runs, as `--device` and the `device` config field name it:
//! `cpu`, `wgpu[:N]`, `vulkan[:N]` or `cuda[:N]`, or several joined by commas
//! (`wgpu:0,wgpu:1`), each batch then split over them. Parsing only: opening a device is
//! `reinbot_model::device`'s, which knows which backends the build has.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A compute backend reinbot can be built with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Backend {
    /// Burn's `flex` CPU backend (always built).
    #[default]
    Cpu,
    /// wgpu on the platform's graphics API (Vulkan, Metal, DirectX 12), WGSL kernels.
    Wgpu,
    /// wgpu pinned to Vulkan, SPIR-V kernels.
    Vulkan,
    /// NVIDIA CUDA.
    Cuda,
}

impl Backend {
    pub const ALL: [Backend; 4] = [Backend::Cpu, Backend::Wgpu, Backend::Vulkan, Backend::Cuda];

    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Wgpu => "wgpu",
            Backend::Vulkan => "vulkan",
            Backend::Cuda => "cuda",
        }
    }

    /// The cargo feature of the `reinbot` CLI that builds it (`None` for the CPU).
    pub fn feature(self) -> Option<&'static str> {
        match self {
            Backend::Cpu => None,
            other => Some(other.name()),
        }
    }
}

/// One device: a backend and, optionally, which of its adapters (none: the backend's default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DeviceSpec {
    pub backend: Backend,
    pub index: Option<usize>,
}

impl DeviceSpec {
    pub const CPU: DeviceSpec = DeviceSpec {
        backend: Backend::Cpu,
        index: None,
    };
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            Some(i) => write!(f, "{}:{i}", self.backend.name()),
            None => f.write_str(self.backend.name()),
        }
    }
}

/// A `--device` value that names no device.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "device `{given}`: {why}; expected cpu, wgpu[:N], vulkan[:N] or cuda[:N], several joined \
     by commas (wgpu:0,wgpu:1)"
)]
pub struct DeviceParseError {
    pub given: String,
    pub why: String,
}

impl FromStr for DeviceSpec {
    type Err = DeviceParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |why: String| DeviceParseError {
            given: s.to_string(),
            why,
        };
        let (name, index) = match s.trim().split_once(':') {
            Some((name, index)) => {
                let index = index
                    .parse::<usize>()
                    .map_err(|_| err(format!("`{index}` is not an adapter number")))?;
                (name, Some(index))
            }
            None => (s.trim(), None),
        };
        let backend = Backend::ALL
            .into_iter()
            .find(|b| b.name() == name)
            .ok_or_else(|| err(format!("no backend is called `{name}`")))?;
        if backend == Backend::Cpu && index.is_some() {
            return Err(err("the CPU is one device; write `cpu`".into()));
        }
        Ok(DeviceSpec { backend, index })
    }
}

/// The devices a run uses: the first holds the parameters and the optimiser, and each batch is
/// split over all of them (one shard each).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Devices(Vec<DeviceSpec>);

impl Default for Devices {
    fn default() -> Self {
        Devices(vec![DeviceSpec::CPU])
    }
}

impl Devices {
    pub fn one(spec: DeviceSpec) -> Self {
        Devices(vec![spec])
    }

    /// The device that holds the parameters (and acts, where one device is all a job needs).
    pub fn main(&self) -> DeviceSpec {
        self.0[0]
    }

    pub fn all(&self) -> &[DeviceSpec] {
        &self.0
    }

    pub fn is_cpu(&self) -> bool {
        self.0 == [DeviceSpec::CPU]
    }
}

impl fmt::Display for Devices {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<String> = self.0.iter().map(ToString::to_string).collect();
        f.write_str(&names.join(","))
    }
}

impl FromStr for Devices {
    type Err = DeviceParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let specs = s
            .split(',')
            .map(DeviceSpec::from_str)
            .collect::<Result<Vec<_>, _>>()?;
        let cpus = specs.iter().filter(|d| d.backend == Backend::Cpu).count();
        if cpus > 0 && specs.len() > 1 {
            // The CPU backend already spreads a step over threads (`optim.shards`).
            return Err(DeviceParseError {
                given: s.to_string(),
                why: "the CPU does not join a list of devices; use `cpu` alone (its threads are \
                      `optim.shards`)"
                    .into(),
            });
        }
        Ok(Devices(specs))
    }
}

impl Serialize for Devices {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Devices {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_names_parse_print_and_refuse_what_names_no_device() {
        for s in ["cpu", "wgpu", "wgpu:1", "vulkan:0", "cuda", "wgpu:0,wgpu:1"] {
            let d: Devices = s.parse().unwrap();
            assert_eq!(d.to_string(), s);
        }
        let two: Devices = "vulkan:0,vulkan:1".parse().unwrap();
        assert_eq!(two.all().len(), 2);
        assert_eq!(
            two.main(),
            DeviceSpec {
                backend: Backend::Vulkan,
                index: Some(0)
            }
        );
        assert!(Devices::default().is_cpu());
        for (bad, says) in [
            ("gpu", "no backend is called `gpu`"),
            ("wgpu:x", "`x` is not an adapter number"),
            ("cpu:1", "the CPU is one device"),
            ("cpu,wgpu", "does not join a list"),
        ] {
            let e = bad.parse::<Devices>().unwrap_err().to_string();
            assert!(
                e.contains(says) && e.contains("expected cpu, wgpu[:N]"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_device_list_is_a_string_in_toml() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct C {
            device: Devices,
        }
        let c = C {
            device: "wgpu:0,wgpu:1".parse().unwrap(),
        };
        let text = toml::to_string(&c).unwrap();
        assert_eq!(text.trim(), r#"device = "wgpu:0,wgpu:1""#);
        assert_eq!(toml::from_str::<C>(&text).unwrap(), c);
        let e = toml::from_str::<C>(r#"device = "tpu""#).unwrap_err();
        assert!(e.to_string().contains("no backend is called `tpu`"), "{e}");
    }
}
