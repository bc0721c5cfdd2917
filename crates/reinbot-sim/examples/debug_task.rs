//! Developer tool: trace the scripted expert on one task, or scan seeds for failures.
//! `cargo run --release --example debug_task -- TASK EPISODE [SLOPPINESS] [NOISE]`
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = Task::from_name(&args[1]).unwrap();
    let sloppiness: f32 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(0.3);
    let noise: f32 = args.get(4).map(|s| s.parse().unwrap()).unwrap_or(0.0);
    let t = Task::all().iter().position(|x| *x == task).unwrap();
    let mut env = Env::new(SimConfig::default()).unwrap();
    let run = |env: &mut Env, e: usize, trace: bool| {
        let s = 0u64.wrapping_mul(0x100_0000_01B3) ^ ((t as u64) << 32) ^ e as u64;
        let mut rng = ChaCha8Rng::seed_from_u64(s);
        prepare(env, task, rng.random()).unwrap();
        let style = ExpertStyle::sample(&mut rng, sloppiness, noise);
        let start = env.state();
        let mut expert = Expert::plan(task, env, style, rng.random()).unwrap();
        let mut ok = false;
        for i in 0..env.config().ep_len {
            if expert.done() {
                break;
            }
            let a = expert.act(env);
            env.step(&a).unwrap();
            let s = env.state();
            ok = task.success(&start, &s);
            if trace {
                let b = task.block().map(|b| s.block(b).pos).unwrap_or_default();
                let yaw = task.block().map(|b| s.block(b).yaw()).unwrap_or_default();
                println!(
                    "{i:3} a=[{:5.2} {:5.2} {:5.2} {:5.2} {:2}] tcp=({:.3},{:.3},{:.3}) yaw={:.2} w={:.3} g={:?} blk=({:.3},{:.3},{:.3} y{:.2}) drawer={:.3} slider={:.3} ok={}",
                    a[0],
                    a[1],
                    a[2],
                    a[3],
                    a[4],
                    s.tcp.x,
                    s.tcp.y,
                    s.tcp.z,
                    s.yaw,
                    env.gripper_width(),
                    s.grasped,
                    b.x,
                    b.y,
                    b.z,
                    yaw,
                    s.drawer,
                    s.slider,
                    ok
                );
            }
            if ok {
                break;
            }
        }
        (ok, style)
    };
    if args[2] == "scan" {
        for e in 0..100 {
            let (ok, style) = run(&mut env, e, false);
            if !ok {
                println!("episode {e} failed: {style:?}");
            }
        }
    } else {
        let e: usize = args[2].parse().unwrap();
        let (ok, style) = run(&mut env, e, true);
        println!("{ok} {style:?}");
    }
}
