//! Developer tool: run the scripted expert through chains and trace the first failure.
//! `cargo run --release --example debug_chain -- FIRST_CHAIN COUNT`
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let first: u64 = args[1].parse().unwrap();
    let count: u64 = args[2].parse().unwrap();
    let sampler = ChainSampler::new(0, 0);
    let mut env = Env::new(SimConfig::default()).unwrap();
    for i in first..first + count {
        let chain = sampler.chain(i);
        env.reset_to(&chain.initial);
        let mut rng = ChaCha8Rng::seed_from_u64(i << 20);
        for task in chain.tasks.iter().copied() {
            let style = ExpertStyle::sample(&mut rng, 0.3, 0.0);
            let before = env.state();
            let r = run_expert(&mut env, task, style, rng.random(), 240, true, |_, _| {});
            let after = env.state();
            match r {
                Ok(ep) if ep.success => continue,
                other => {
                    println!(
                        "chain {i}: {:?} failed at {} ({:?})",
                        chain.tasks,
                        task.name(),
                        other.map(|e| e.steps)
                    );
                    println!(
                        "  before: sym {:?} tcp {:?} grasped {:?}",
                        before.symbolic(),
                        before.tcp,
                        before.grasped
                    );
                    println!(
                        "  after:  sym {:?} tcp {:?} grasped {:?} drawer {:.3} slider {:.3} switch {:.3}",
                        after.symbolic(),
                        after.tcp,
                        after.grasped,
                        after.drawer,
                        after.slider,
                        after.switch
                    );
                    for b in BlockId::ALL {
                        println!(
                            "   {:?} before {:?} after {:?} yaw {:.2}->{:.2}",
                            b,
                            before.block(b).pos,
                            after.block(b).pos,
                            before.block(b).yaw(),
                            after.block(b).yaw()
                        );
                    }
                    break;
                }
            }
        }
    }
}
