//! `reinbot`: the command line over the reinbot crates.

mod data_cmd;
mod reward_cmd;
mod sim_cmd;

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

#[derive(Subcommand)]
enum Command {
    /// The built-in tabletop simulator: render scenes, run scripted experts, benchmark.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
    /// Collect a mixed-quality dataset (expert, noisy, failed, play) from the simulator.
    Collect(data_cmd::CollectArgs),
    /// Bring in data in another format.
    #[command(subcommand)]
    Import(data_cmd::ImportCommand),
    /// Reward densification: sub-goals, dense rewards r1..r4, returns-to-go; image metrics.
    Reward(reward_cmd::RewardArgs),
    /// Inspect datasets.
    #[command(subcommand)]
    Dataset(data_cmd::DatasetCommand),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Sim(cmd) => sim_cmd::run(cmd),
        Command::Collect(args) => data_cmd::run_collect(args),
        Command::Dataset(cmd) => data_cmd::run_dataset(cmd),
        Command::Import(cmd) => data_cmd::run_import(cmd),
        Command::Reward(args) => reward_cmd::run(args),
    }
}
