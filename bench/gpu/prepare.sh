#!/usr/bin/env bash
# Builds, here, what bench/gpu/check.sh runs on a GPU machine that reaches no registry: the
# benchmark and the device tests with the Vulkan backend, stripped, in .gpu-bin/, and the
# Vulkan/EGL loaders as .debs in .gl/ (both git-ignored through .git/info/exclude). Then carry
# `.gpu-bin` and `.gl` with the working tree (64 MiB in all) and run bench/gpu/check.sh there.
set -euo pipefail
cd "$(dirname "$0")/../.."
backend=${BACKEND:-vulkan}
for d in /.gpu-bin/ /.gl/; do
  grep -qxF "$d" .git/info/exclude 2>/dev/null || echo "$d" >> .git/info/exclude
done
cargo build --release -p reinbot -p reinbot-lab --features "reinbot/$backend,reinbot-lab/$backend"
tests=$(cargo test --release -p reinbot-model --features "reinbot-model/$backend" \
  --test device --no-run --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "device" and m.get("executable"):
        print(m["executable"])')
rm -rf .gpu-bin && mkdir -p .gpu-bin
cp target/release/reinbot target/release/reinbot-lab .gpu-bin/
cp "$tests" .gpu-bin/device-tests
strip .gpu-bin/*
if [ ! -d .gl ] || [ -z "$(ls .gl/*.deb 2>/dev/null)" ]; then
  mkdir -p .gl /tmp/amd64/partial
  o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
  # shellcheck disable=SC2086
  apt-get $o update -qq
  # shellcheck disable=SC2086
  (cd .gl && apt-get $o download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
fi
du -sh .gpu-bin .gl
