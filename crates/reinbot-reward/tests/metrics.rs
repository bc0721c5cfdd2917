//! Image metrics against scikit-image (MSE, SSIM) and OpenCV (ORB) on the reference pairs.

use std::path::Path;

use reinbot_core::Image;
use reinbot_reward::metrics::{mse, ssim};
use reinbot_reward::orb::{OrbConfig, orb_match};
use reinbot_reward::rank::spearman;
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
