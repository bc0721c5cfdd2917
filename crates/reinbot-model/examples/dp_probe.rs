use burn::optim::GradientsParams;
use burn::prelude::*;
use reinbot_model::{ModelConfig, synthetic_batch};
use std::time::Instant;

fn main() {
    let cfg = ModelConfig::preset("small").unwrap();
    let device = Device::flex().autodiff();
    let net = cfg.init(&device).unwrap();
    let full = synthetic_batch(&cfg, 16, 1, &device);
    let halves = [
        synthetic_batch(&cfg, 8, 1, &device),
        synthetic_batch(&cfg, 8, 1, &device),
    ];
    for _ in 0..3 {
        let t = Instant::now();
        let (l, _) = net.loss(&full).unwrap();
        let g = GradientsParams::from_grads(l.total.backward(), &net);
        println!(
            "single 16: {:.0} ms ({} grads)",
            t.elapsed().as_secs_f64() * 1e3,
            g.len()
        );
        let t = Instant::now();
        let grads: Vec<GradientsParams> = std::thread::scope(|s| {
            let hs: Vec<_> = halves
                .iter()
                .map(|b| {
                    let net = net.clone();
                    s.spawn(move || {
                        let (l, _) = net.loss(b).unwrap();
                        GradientsParams::from_grads(l.total.backward(), &net)
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        println!(
            "2 threads × 8: {:.0} ms ({} grads each)",
            t.elapsed().as_secs_f64() * 1e3,
            grads[0].len()
        );
    }
}
