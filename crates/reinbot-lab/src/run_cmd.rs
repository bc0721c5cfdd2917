//! `reinbot-lab list` and `reinbot-lab run STUDY [FLAGS]`: a study file names its runner, and
//! the runner's flags are parsed after the study is known.

use anyhow::Result;
use clap::{Args, Parser};
use reinbot_study::cli::{StudyArgs, TwoModeArgs, run_rows, run_table, select_rows};
use reinbot_study::{Runner, Study, run_fig3};

#[derive(Args)]
pub struct ListArgs {
    /// Also list each study's rows.
    #[arg(long)]
    rows: bool,
}

// `--help` after the study is the study's: the runner's flags are only known once it is read.
#[derive(Args)]
#[command(disable_help_flag = true)]
pub struct RunArgs {
    /// A built-in study (`reinbot-lab list`) or a study file (a path ending in .toml).
    #[arg(allow_hyphen_values = true)]
    study: String,
    /// The study's flags; `reinbot-lab run STUDY --help` lists them.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    flags: Vec<String>,
}

/// The flags of a `table` or `sweep` study.
#[derive(Parser)]
struct TableFlags {
    #[command(flatten)]
    args: StudyArgs,
}

/// The flags of the `two_mode` study.
#[derive(Parser)]
struct TwoModeFlags {
    #[command(flatten)]
    args: TwoModeArgs,
}

pub fn list(args: &ListArgs) -> Result<()> {
    println!("{:<10} {:<9} {:>5}  title", "study", "runner", "rows");
    for name in Study::built_in() {
        let study = Study::load(name)?;
        println!(
            "{:<10} {:<9} {:>5}  {}",
            study.name,
            study.runner.name(),
            study.rows.len(),
            study.title
        );
        if args.rows {
            for row in &study.rows {
                println!("{:>27}{}", "", row.name);
            }
        }
    }
    println!(
        "\nRun one with `reinbot-lab run NAME`, or a study file of your own: `reinbot-lab run FILE.toml`."
    );
    Ok(())
}

/// The runner's flags, as if `reinbot-lab run STUDY` were its own command (`--help` prints them).
fn flags<P: Parser>(study: &Study, flags: &[String]) -> P {
    let name = format!("reinbot-lab run {}", study.name);
    let matches = P::command()
        .bin_name(name.clone())
        .about(study.title.clone())
        .get_matches_from(std::iter::once(name).chain(flags.iter().cloned()));
    P::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

pub fn run(args: &RunArgs) -> Result<()> {
    if args.study == "--help" || args.study == "-h" {
        println!(
            "Usage: reinbot-lab run STUDY [FLAGS]...\n\nSTUDY: {} (`reinbot-lab list`), or a study file (.toml).\nThe study's flags: reinbot-lab run STUDY --help",
            Study::built_in().collect::<Vec<_>>().join(", ")
        );
        return Ok(());
    }
    let study = Study::load(&args.study)?;
    match study.runner {
        Runner::Table => run_table(&study, &flags::<TableFlags>(&study, &args.flags).args)?,
        Runner::TwoMode => {
            let mut two = flags::<TwoModeFlags>(&study, &args.flags).args;
            two.recipe = two.recipe.or_else(|| study.recipe.clone());
            two.ep_len = two.ep_len.or(study.ep_len);
            let rows = select_rows(study.rows.clone(), &two.rows)?;
            let out = two.out.clone().unwrap_or_else(|| study.out.clone());
            let cfg = two.config(study.rewards)?;
            run_rows(&study.title, &rows, &cfg, &two.seeds, &out)?;
        }
        Runner::Sweep => {
            let table = flags::<TableFlags>(&study, &args.flags).args;
            let rows = select_rows(study.rows.clone(), &table.rows)?;
            let cfg = table.config()?;
            let seeds = if table.seeds.is_empty() {
                vec![cfg.seed]
            } else {
                table.seeds.clone()
            };
            let out = table.out.clone().unwrap_or_else(|| study.out.clone());
            let o = run_fig3(&study.title, &rows, &cfg, &seeds, &out)?;
            println!("{}", o.markdown);
            println!(
                "{:.0} s; fig3.md, fig3.png and each seed's runs in {}",
                o.seconds,
                out.display()
            );
        }
    }
    Ok(())
}
