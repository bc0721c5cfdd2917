//! How large the decoded-episode cache of a [`WindowLoader`](crate::window::WindowLoader)
//! should be.
//!
//! Training draws windows at random over the whole dataset, so a cache smaller than the
//! decoded data re-reads and re-decodes an episode on almost every draw: on the 121,846-frame
//! camera dataset (4.8 GB decoded) a 4 GB cache served 15 windows/s against 290,711 at 8 GB.
//! The budget is therefore sized from the data, not fixed.

use crate::lerobot::LeRobotDataset;
use crate::lerobot::info::INDEX_COLUMNS;

/// Headroom over the estimated decoded size (the estimate ignores per-allocation overhead).
const HEADROOM: f64 = 1.1;
/// Share of the memory available now that the cache may take (the model, the optimiser and
/// the batch pipeline need the rest).
const AVAILABLE_SHARE: f64 = 0.5;
/// The budget when the available memory cannot be read (non-Linux systems).
const FALLBACK_CAP: usize = 4096 << 20;

/// Bytes one frame of the features `keep` accepts takes once decoded: camera pixels as u8,
/// numbers as f32 (LeRobot's index columns are not kept in memory).
pub fn decoded_frame_bytes(ds: &LeRobotDataset, keep: impl Fn(&str) -> bool) -> usize {
    ds.features()
        .iter()
        .filter(|(k, _)| keep(k) && !INDEX_COLUMNS.contains(&k.as_str()))
        .map(|(_, f)| match f.dtype.as_str() {
            "image" | "video" | "bool" => f.numel(),
            "int64" => 8 * f.numel(),
            _ => 4 * f.numel(),
        })
        .sum()
}

/// Bytes the episodes `episodes` accepts (by position) take once decoded, with the features
/// `features` accepts.
pub fn decoded_bytes(
    ds: &LeRobotDataset,
    episodes: impl Fn(usize) -> bool,
    features: impl Fn(&str) -> bool,
) -> usize {
    let frames: usize = ds
        .episodes()
        .iter()
        .enumerate()
        .filter(|(i, _)| episodes(*i))
        .map(|(_, e)| e.length)
        .sum();
    frames * decoded_frame_bytes(ds, features)
}

/// The cache budget for `decoded` bytes of data: all of it with headroom, but no more than
/// half the memory `available` now (4 GB when that is unknown).
pub fn auto_budget(decoded: usize, available: Option<usize>) -> usize {
    let want = (decoded as f64 * HEADROOM) as usize;
    let cap = available.map_or(FALLBACK_CAP, |a| (a as f64 * AVAILABLE_SHARE) as usize);
    want.min(cap)
}

/// Memory the kernel says could be allocated now without swapping (`MemAvailable` in
/// `/proc/meminfo`); `None` where that file does not exist or cannot be parsed.
pub fn available_memory() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_mem_available(&text)
}

fn parse_mem_available(meminfo: &str) -> Option<usize> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut parts = line.split_whitespace().skip(1);
    let kib: usize = parts.next()?.parse().ok()?;
    match parts.next() {
        Some("kB") => Some(kib << 10),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GB: usize = 1 << 30;

    #[test]
    fn the_whole_dataset_fits_when_memory_allows() {
        // The mixed camera dataset: 4.8 GB decoded on a 23 GB machine with 21 GB free.
        let b = auto_budget(4_800_000_000, Some(21 * GB));
        assert!(b >= 4_800_000_000, "{b}");
        assert!(b > 4096 << 20, "above the old fixed 4 GB: {b}");
    }

    #[test]
    fn the_budget_leaves_half_the_available_memory() {
        assert_eq!(auto_budget(40 * GB, Some(16 * GB)), 8 * GB);
    }

    #[test]
    fn a_small_dataset_gets_a_small_budget() {
        assert_eq!(auto_budget(100 << 20, Some(16 * GB)), 110 << 20);
    }

    #[test]
    fn unknown_memory_falls_back_to_4_gb() {
        assert_eq!(auto_budget(10 * GB, None), 4096 << 20);
        assert_eq!(auto_budget(GB, None), (GB as f64 * 1.1) as usize);
    }

    #[test]
    fn meminfo_is_parsed_in_kib() {
        let text =
            "MemTotal:       24000000 kB\nMemFree:        100 kB\nMemAvailable:   22000000 kB\n";
        assert_eq!(parse_mem_available(text), Some(22_000_000 << 10));
        assert_eq!(parse_mem_available("MemTotal: 5 kB\n"), None);
        assert_eq!(parse_mem_available("MemAvailable: many kB\n"), None);
    }
}
