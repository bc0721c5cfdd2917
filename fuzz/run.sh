#!/usr/bin/env bash
# Fuzzes reinbot's readers of outside input with libFuzzer (cargo-fuzz, nightly toolchain).
#
#   fuzz/run.sh TARGET SECONDS [libFuzzer flags…]   one target (or `all`) for SECONDS each
#   fuzz/run.sh --smoke [RUNS]                      every target for RUNS executions (2000, seed 1)
#   fuzz/run.sh --list                              the targets
#
# Targets: npy, npz, pickle (CALVIN's files), lerobot (a LeRobot v3 dataset with one file
# replaced), request (the server's msgpack-numpy decoder), config (recipe, run and model
# configs), checkpoint (safetensors weights and config.json). Each starts from fuzz/seeds/TARGET
# and keeps what it learns in fuzz/corpus/TARGET (not committed); a crash lands in
# fuzz/artifacts/TARGET/ — copy it to fuzz/regressions/TARGET/ once fixed, where
# `cargo test --workspace` replays it.
#
# Built without a sanitizer: the code is safe Rust, so what a fuzzer can find is a panic, a hang
# or an allocation beyond the limit, which libFuzzer catches by itself, at 2-3× the speed.
set -euo pipefail
cd "$(dirname "$0")"

TARGETS=(npy npz pickle lerobot request config checkpoint)
if [[ "${1:-}" == "--list" ]]; then
  printf '%s\n' "${TARGETS[@]}"
  exit 0
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
TOOLCHAIN=+nightly
cargo $TOOLCHAIN fuzz build -O -s none >&2

# Limits every run holds to: libFuzzer's default 2 GB of memory, 10 s per input.
LIMITS=(-rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -max_len=131072 -print_final_stats=1)

run_target() {
  local target=$1
  shift
  mkdir -p "corpus/$target" "artifacts/$target"
  cp -n "seeds/$target/"* "corpus/$target/" 2>/dev/null || true
  if [[ "$target" == checkpoint ]]; then
    export REINBOT_FUZZ_WRITE_SEED="$PWD/corpus/$target"
  fi
  local bin
  bin="target/x86_64-unknown-linux-gnu/release/$target"
  "$bin" "corpus/$target" "${LIMITS[@]}" -artifact_prefix="artifacts/$target/" "$@" \
    2> "artifacts/$target.log" || { tail -n 40 "artifacts/$target.log" >&2; return 1; }
  local runs cov
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "artifacts/$target.log" | grep -o '[0-9]*$')
  cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "artifacts/$target.log" | tail -n 1)
  printf '%-10s %10s executions  %s\n' "$target" "$runs" "$cov"
}

if [[ "${1:-}" == "--smoke" ]]; then
  runs=${2:-2000}
  # A fixed seed rather than the clock's, so that one run's mutations are not a draw of their
  # own (coverage can still differ a little between machines: temporary paths differ).
  for t in "${TARGETS[@]}"; do run_target "$t" -runs="$runs" -seed=1; done
  exit 0
fi

target=${1:?usage: fuzz/run.sh TARGET SECONDS [libFuzzer flags…] | --smoke [RUNS] | --list}
seconds=${2:?usage: fuzz/run.sh TARGET SECONDS}
shift 2
if [[ "$target" == all ]]; then
  for t in "${TARGETS[@]}"; do run_target "$t" -max_total_time="$seconds" "$@"; done
else
  run_target "$target" -max_total_time="$seconds" "$@"
fi
