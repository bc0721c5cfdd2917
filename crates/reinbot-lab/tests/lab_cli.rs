//! `reinbot-lab` as a researcher runs it: the built-in studies are listed, a study file of
//! one's own runs end to end at tiny size, and a bad one is refused before anything trains.

use std::process::{Command, Output};

fn lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reinbot-lab"))
        .args(args)
        .output()
        .expect("run reinbot-lab")
}

fn text(o: &Output) -> String {
    format!(
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn list_shows_every_built_in_study_with_its_runner_and_rows() {
    let o = lab(&["list", "--rows"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for (name, runner, rows) in [
        ("demo", "table", 2),
        ("table1", "table", 31),
        ("table2", "table", 6),
        ("fig3", "sweep", 7),
        ("fig5", "table", 4),
        ("two_mode", "two_mode", 10),
        ("detours", "two_mode", 8),
    ] {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("{name} not listed:\n{out}"));
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(
            (cols[1], cols[2]),
            (runner, rows.to_string().as_str()),
            "{line}"
        );
    }
    assert!(out.contains("w/o r3 (behaviour smoothness)"), "{out}");
    // The study's own flags, under its own name.
    let o = lab(&["run", "two_mode", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && help.contains("reinbot-lab run two_mode"),
        "{}",
        text(&o)
    );
    assert!(
        help.contains("--seeds") && help.contains("--episodes"),
        "{help}"
    );
}

#[test]
fn a_study_file_of_ones_own_runs_and_a_bad_one_is_refused_before_training() {
    let tmp = tempfile::tempdir().unwrap();
    let study = tmp.path().join("mine.toml");
    std::fs::write(
        &study,
        "title = \"Mine: GR-1 and filtered GR-1\"\nrunner = \"table\"\nout = \"unused\"\n\
         [[rows]]\nname = \"GR-1 (all data)\"\ntrain = { variant = \"gr1\" }\n\
         [[rows]]\nname = \"GR-1 (successful episodes)\"\ntrain = { variant = \"gr1\", successful_only = true }\n",
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = lab(&[
        "run",
        study.to_str().unwrap(),
        "--recipe",
        "tiny",
        "--out",
        out.to_str().unwrap(),
        "--pretrain-steps",
        "4",
        "--finetune-steps",
        "2",
        "--batch",
        "4",
        "--chains",
        "2",
        "--ep-len",
        "20",
        "--chain-len",
        "1",
        "--envs",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("Mine: GR-1 and filtered GR-1"), "{table}");
    assert!(table.contains("| GR-1 (successful episodes) |"), "{table}");
    assert!(out.join("table.md").exists());

    // An option GR-1 cannot use is refused by the file, row and flag, before any data is made.
    std::fs::write(
        &study,
        "title = \"t\"\nrunner = \"table\"\nout = \"o\"\n[[rows]]\nname = \"GR-1, m = 0.5\"\n\
         train = { variant = \"gr1\", expectile = 0.5 }\n",
    )
    .unwrap();
    let fresh = tmp.path().join("fresh");
    let o = lab(&[
        "run",
        study.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        err.contains("mine.toml") && err.contains("GR-1, m = 0.5") && err.contains("--expectile"),
        "{err}"
    );
    assert!(
        !fresh.exists(),
        "nothing may be written for a refused study"
    );
}
