//! `reinbot devices`: what `--device` can name in this build on this machine.

use anyhow::Result;
use clap::Args;
use reinbot_model::device;

#[derive(Args)]
pub struct DevicesArgs {
    /// Print the list as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: DevicesArgs) -> Result<()> {
    let listed = device::list();
    if args.json {
        let rows: Vec<serde_json::Value> = listed
            .iter()
            .map(|(backend, found)| match found {
                Ok(adapters) => serde_json::json!({
                    "backend": backend.name(),
                    "adapters": adapters.iter().map(|a| serde_json::json!({
                        "device": a.spec.to_string(),
                        "name": a.name,
                        "target": a.target,
                    })).collect::<Vec<_>>(),
                }),
                Err(why) => serde_json::json!({"backend": backend.name(), "absent": why}),
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    for (backend, found) in &listed {
        match found {
            Ok(adapters) if adapters.is_empty() => {
                println!(
                    "{:<7} built, but this machine offers no adapter",
                    backend.name()
                )
            }
            Ok(adapters) => {
                for a in adapters {
                    let target = a
                        .target
                        .as_deref()
                        .map_or(String::new(), |t| format!(" ({t})"));
                    println!("{:<9} {}{target}", a.spec.to_string(), a.name);
                }
            }
            Err(why) => println!("{:<9} {why}", backend.name()),
        }
    }
    println!(
        "GPU memory is not reported by Burn 0.22's device API; `nvidia-smi` or `vulkaninfo \
         --summary` show it."
    );
    Ok(())
}
