//! `reinbot`: the command line over the reinbot crates.

// The doc comments here are `--help` text for clap, written for a terminal, not rustdoc.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

mod data_cmd;
mod devices_cmd;
mod eval_cmd;
mod inspect_cmd;
mod model_cmd;
mod reward_cmd;
mod serve_cmd;
mod sim_cmd;
mod train_cmd;
mod viz_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "reinbot",
    version,
    about = "ReinboT-style vision-language-action policies: simulate, collect, reward, train, evaluate, serve."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Made once per process: the size of its largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// The built-in tabletop simulator: render scenes, run scripted experts, benchmark.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
    /// Collect a mixed-quality dataset (expert, noisy, failed, play) from the simulator, or a
    /// trained policy's rollouts (`--policy RUN`).
    Collect(data_cmd::CollectArgs),
    /// Bring in data in another format.
    #[command(subcommand)]
    Import(data_cmd::ImportCommand),
    /// Reward densification: sub-goals, dense rewards r1..r4, returns-to-go; image metrics.
    Reward(reward_cmd::RewardArgs),
    /// Inspect datasets.
    #[command(subcommand)]
    Dataset(data_cmd::DatasetCommand),
    /// Look at an episode in the rerun viewer: cameras, state, actions, sub-goals, rewards and
    /// returns on one timeline (an .rrd file, or a live viewer with --spawn).
    Viz(viz_cmd::VizArgs),
    /// Train a policy (ReinboT, GR-1 or RWR): pre-training, fine-tuning, resume.
    Train(train_cmd::TrainArgs),
    /// Compute a frozen ViT's features of every frame once, into DATASET/features, for
    /// `train --feature-store` (memory-mapped, keyed by the encoder's weights).
    Features(train_cmd::FeaturesArgs),
    /// Redraw a run's loss curves (RUN/loss.png) from its metrics.
    Plot(train_cmd::PlotArgs),
    /// The whole pipeline on the built-in simulator: collect mixed-quality data, reward it,
    /// train ReinboT and GR-1 on it (tiny, proprio + language), evaluate both on 50 CALVIN
    /// chains, print the comparison (about 4 minutes on 2 cores after the build; writes runs/demo/).
    Demo(reinbot_study::cli::StudyArgs),
    /// Evaluate a policy on CALVIN-protocol chains in the built-in simulator.
    Eval(eval_cmd::EvalArgs),
    /// Serve a policy over openpi's websocket + msgpack-numpy protocol (robots, simulators).
    Serve(serve_cmd::ServeArgs),
    /// The network: parameter summary, pretrained text encoder.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// The devices `--device` can name: each backend this build has, its adapters on this
    /// machine, and why a backend is absent.
    Devices(devices_cmd::DevicesArgs),
}

fn main() -> anyhow::Result<()> {
    reinbot_model::keep_tensor_buffers();
    reinbot_study::cli::init_logging();
    let cli = Cli::parse();
    // The server keeps SIGPIPE ignored: a robot that hangs up ends its connection only.
    reinbot_study::cli::default_sigpipe(matches!(cli.command, Command::Serve(_)));
    match cli.command {
        Command::Sim(cmd) => sim_cmd::run(cmd),
        Command::Collect(args) => data_cmd::run_collect(args),
        Command::Dataset(cmd) => data_cmd::run_dataset(cmd),
        Command::Viz(args) => viz_cmd::run(args),
        Command::Import(cmd) => data_cmd::run_import(cmd),
        Command::Reward(args) => reward_cmd::run(args),
        Command::Train(args) => train_cmd::run(args),
        Command::Features(args) => train_cmd::features(args),
        Command::Plot(args) => train_cmd::plot(args),
        Command::Eval(args) => eval_cmd::run(args),
        Command::Demo(args) => {
            reinbot_study::cli::run_table(&reinbot_study::Study::load("demo")?, &args)?;
            Ok(())
        }
        Command::Serve(args) => serve_cmd::run(args),
        Command::Model(cmd) => model_cmd::run(cmd),
        Command::Devices(args) => devices_cmd::run(args),
    }
}
