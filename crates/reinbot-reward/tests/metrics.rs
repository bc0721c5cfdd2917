//! Image metrics against scikit-image (MSE, SSIM) and OpenCV (ORB) on the reference pairs.

use std::path::Path;

use reinbot_core::Image;
use reinbot_reward::metrics::{mse, ssim};
use reinbot_reward::orb::{OrbConfig, orb_match};
use serde_json::Value;

fn data() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn load(rel: &str) -> Image {
    reinbot_core::image::decode_png(&std::fs::read(data().join(rel)).unwrap()).unwrap()
}

fn pairs() -> Vec<(Value, Image, Image)> {
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(data().join("metrics.json")).unwrap())
            .unwrap();
    m["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p.clone(),
                load(p["a"].as_str().unwrap()),
                load(p["b"].as_str().unwrap()),
            )
        })
        .collect()
}

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|a, b| v[*a].total_cmp(&v[*b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        for k in i..=j {
            r[idx[k]] = (i + j) as f64 / 2.0;
        }
        i = j + 1;
    }
    r
}

fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = rb.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn mse_matches_scikit_image_exactly() {
    for (p, a, b) in pairs() {
        let want = p["mse"].as_f64().unwrap();
        assert!(
            (mse(&a, &b) - want).abs() <= 1e-12 * want.max(1.0),
            "{}: {} vs {want}",
            p["id"],
            mse(&a, &b)
        );
    }
}

#[test]
fn ssim_is_within_1e3_of_scikit_image_on_every_pair() {
    for (p, a, b) in pairs() {
        let want = p["ssim_rgb"].as_f64().unwrap();
        let got = ssim(&a, &b);
        assert!(
            (got - want).abs() < 1e-3,
            "{} ({}): {got} vs {want}",
            p["id"],
            p["kind"]
        );
    }
}

#[test]
fn orb_ratios_rank_the_pairs_like_opencv() {
    let cfg = OrbConfig::default();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for (p, a, b) in pairs() {
        let m = orb_match(&a, &b, &cfg);
        eprintln!(
            "{} {:<22} ours kp {:>3}/{:>3} matches {:>3} ratio {:.3} | opencv {}",
            p["id"],
            p["kind"].as_str().unwrap(),
            m.kp_a,
            m.kp_b,
            m.matches,
            m.ratio,
            p["orb"]["small_patch"]["match_ratio"]
        );
        ours.push(m.ratio);
        theirs.push(p["orb"]["small_patch"]["match_ratio"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&m.ratio));
    }
    let rho = spearman(&ours, &theirs);
    eprintln!("Spearman {rho:.3}");
    assert!(rho >= 0.8, "Spearman {rho:.3}");
    // Identical images match fully.
    let (_, a, _) = &pairs()[0];
    assert_eq!(orb_match(a, a, &cfg).ratio, 1.0);
}
