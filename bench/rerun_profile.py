#!/usr/bin/env python3
"""Prints the `[profile.release.package]` block of Cargo.toml: the crates that only the rerun
SDK brings in and that take long to build, each built unoptimised.

    CARGO_TARGET_DIR=/tmp/rr cargo build --release -p rerun --timings
    python3 bench/rerun_profile.py /tmp/rr/cargo-timings/cargo-timing-*.html [--min-seconds 8]

A crate is "rerun's only" when `cargo tree -p rerun` has it and the rest of the workspace
(without reinbot-viz) does not; a name locked at several versions is given with its version.
Standard library only.
"""

import argparse
import collections
import json
import re
import subprocess
import sys
from pathlib import Path


def tree(args):
    out = subprocess.run(
        ["cargo", "tree", "-e", "normal,build,dev", "--prefix", "none", "-f", "{p}", *args],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return {re.sub(r" \(.*", "", line).strip() for line in out.splitlines() if line.strip()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("timings", type=Path, help="cargo-timing-*.html of a rerun build")
    ap.add_argument("--min-seconds", type=float, default=8.0)
    a = ap.parse_args()

    html = a.timings.read_text()
    units = json.loads(re.search(r"const UNIT_DATA = (\[.*?\]);\n", html, re.S).group(1))
    seconds = collections.Counter()
    for u in units:
        seconds[f"{u['name']} v{u['version']}"] += u["duration"]

    only_rerun = tree(["-p", "rerun"]) - tree(["--workspace", "--exclude", "reinbot-viz"])
    versions = collections.Counter(
        line.split('"')[1]
        for line in Path("Cargo.lock").read_text().splitlines()
        if line.startswith("name = ")
    )
    chosen = sorted(
        ((s, k) for k, s in seconds.items() if k in only_rerun and s >= a.min_seconds),
        reverse=True,
    )
    total = sum(seconds.values())
    print(
        f"# {len(chosen)} crates, {sum(s for s, _ in chosen) / 60:.0f} of the build's "
        f"{total / 60:.0f} CPU-minutes",
        file=sys.stderr,
    )
    print("[profile.release.package]")
    for _, key in chosen:
        name, version = key.split(" v", 1)
        spec = f"{name}@{version}" if versions[name] > 1 else name
        print(f'"{spec}" = {{ opt-level = 0 }}')


if __name__ == "__main__":
    main()
