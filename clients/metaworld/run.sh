#!/usr/bin/env bash
# The Meta-World round trip in Meta-World's own conventions: collect (its scripted experts under
# action noise, the `corner` camera, written by lerobot's writer) → reinbot reward → reinbot
# train (ReinboT and GR-1) → reinbot serve → evaluate over the openpi protocol on held-out
# placements. Prints each policy's success rates and writes OUT/table.md.
#
#   bash clients/metaworld/run.sh            # defaults below
#   STEPS=600 EPISODES=5 bash clients/metaworld/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."

OUT=${OUT:-runs/metaworld}
CAMERA=${CAMERA:-corner}       # or none: state only
TASKS=${TASKS:-drawer-close-v3,button-press-topdown-v3,reach-v3}
EPISODES=${EPISODES:-12}       # per task and noise level when collecting
NOISE=${NOISE:-0,0.1}
PRESET=${PRESET:-tiny}
STEPS=${STEPS:-3000}
BATCH=${BATCH:-16}
EVAL_EPISODES=${EVAL_EPISODES:-10}
SEED=${SEED:-0}
PORT=${PORT:-8765}

# shellcheck source=clients/metaworld/venvs.sh
source clients/metaworld/venvs.sh   # VENV, LEROBOT_VENV, PY
cargo build --release -q -p reinbot --features reinbot/rerun
R=target/release/reinbot

"$PY" clients/metaworld/bridge.py collect --out "$OUT/data" --tasks "$TASKS" \
  --writer-python "$LEROBOT_VENV/bin/python" --camera "$CAMERA" \
  --episodes "$EPISODES" --noise "$NOISE" --seed "$SEED"
"$R" dataset inspect "$OUT/data"
"$R" reward "$OUT/data" --config clients/metaworld/reward.toml --summary

{
  echo "| policy | $(echo "$TASKS" | sed 's/,/ | /g') | mean |"
  echo "|---|$(echo "$TASKS" | sed 's/[^,]*/---/g; s/,/|/g')|---|"
} > "$OUT/table.md"
for variant in reinbot gr1; do
  "$R" train --dataset "$OUT/data" --preset "$PRESET" --variant "$variant" \
    --out "$OUT/$variant" --steps "$STEPS" --batch "$BATCH" --seed "$SEED"
  "$R" serve --checkpoint "$OUT/$variant" --host 127.0.0.1 --port "$PORT" &
  server=$!
  trap 'kill $server 2>/dev/null || true' EXIT
  "$PY" clients/metaworld/bridge.py evaluate --port "$PORT" --tasks "$TASKS" --camera "$CAMERA" \
    --episodes "$EVAL_EPISODES" --seed "$SEED" --out "$OUT/$variant/metaworld.json"
  kill -INT "$server"; wait "$server" || true
  "$PY" - "$OUT/$variant/metaworld.json" "$variant" "$TASKS" >> "$OUT/table.md" <<'PYEOF'
import json, sys
r = json.load(open(sys.argv[1]))
cells = [f"{100 * r['tasks'][t]['success_rate']:.0f}%" for t in sys.argv[3].split(",")]
print(f"| {sys.argv[2]} | " + " | ".join(cells) + f" | {100 * r['mean_success_rate']:.0f}% |")
PYEOF
done
echo
cat "$OUT/table.md"
