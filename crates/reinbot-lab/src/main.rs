//! `reinbot-lab`: the lab beside the product. The studies behind docs/STUDIES.md as data
//! (`studies/*.toml`: `list`, `run`), the benchmarks, and the races against the PyTorch twin
//! and the Python reward reference. A user's pipeline is the `reinbot` binary.

// The doc comments here are `--help` text for clap, written for a terminal, not rustdoc.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

mod bench_cmd;
mod bench_model_cmd;
mod features_bench;
mod python_peer;
mod reward_bench;
mod run_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "reinbot-lab",
    version,
    about = "The reinbot lab: the paper's tables and figures as study files, benchmarks, races against the Python peers."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The built-in studies (studies/*.toml): name, how each runs, its rows and title.
    List(run_cmd::ListArgs),
    /// Run a study: collect and reward its data, train every row, evaluate, print the table
    /// (`reinbot-lab run STUDY --help` lists the study's flags).
    Run(run_cmd::RunArgs),
    /// Benchmarks (each reports ratios against a baseline run in the same command).
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
}

fn main() -> anyhow::Result<()> {
    reinbot_model::keep_tensor_buffers();
    reinbot_study::cli::init_logging();
    let cli = Cli::parse();
    // The serving benchmarks keep SIGPIPE ignored: a client that hangs up is an error there.
    use bench_cmd::BenchCommand::{Serve, Soak};
    reinbot_study::cli::default_sigpipe(matches!(
        cli.command,
        Command::Bench(Serve { .. } | Soak { .. })
    ));
    match cli.command {
        Command::List(args) => run_cmd::list(&args),
        Command::Run(args) => run_cmd::run(&args),
        Command::Bench(cmd) => bench_cmd::run(cmd),
    }
}
