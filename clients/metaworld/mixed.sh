#!/usr/bin/env bash
# Meta-World mixed-quality study (docs/STUDIES.md): per seed, the scripted experts clean, under
# action noise and under a constant bias, plus rollouts of a weak GR-1 trained on those briefly
# (the paper's failure data), all through lerobot's writer in Meta-World's own conventions;
# then each row of the table trained on it, served by `reinbot serve` and evaluated over the
# openpi protocol on held-out placements. Prints OUT/table.md: success per row and seed, and
# each row's paired difference from GR-1 (all data) and from filtered BC with 95% t-intervals.
#
#   bash clients/metaworld/mixed.sh                  # seeds 0-4, the defaults below
#   SEEDS=0 ROWS=gr1,advantage bash clients/metaworld/mixed.sh
#
# Rows: gr1, top50 (filtered BC: GR-1 on each task's top half by return), reinbot (dense, full),
# advantage, value-advantage; and sparse-value, outcome-advantage, top50-advantage, top50-reinbot.
#
# Finished pieces (a seed's data, a row's evaluation) are kept in OUT and not run again.
set -euo pipefail
cd "$(dirname "$0")/../.."

OUT=${OUT:-runs/metaworld-mixed}
SEEDS=${SEEDS:-0,1,2,3,4}
ROWS=${ROWS:-gr1,top50,reinbot,advantage,value-advantage}
TASKS=${TASKS:-drawer-close-v3,button-press-topdown-v3,reach-v3}
EPISODES=${EPISODES:-10}       # per task at each noise and bias level
NOISE=${NOISE:-0,0.3}
BIAS=${BIAS:-0.6}
WEAK_STEPS=${WEAK_STEPS:-300}  # the weak policy: GR-1 after this many steps
WEAK_EPISODES=${WEAK_EPISODES:-10}
WEAK_NOISE=${WEAK_NOISE:-0.1}
STEPS=${STEPS:-3000}
BATCH=${BATCH:-16}
EVAL_EPISODES=${EVAL_EPISODES:-20}
PORT=${PORT:-8766}
REWARD=clients/metaworld/discounted.toml

# shellcheck source=clients/metaworld/venvs.sh
source clients/metaworld/venvs.sh   # VENV, LEROBOT_VENV, PY
BRIDGE=clients/metaworld/bridge.py
cargo build --release -q -p reinbot
R=target/release/reinbot

# `reinbot train` flags of each row.
row_flags() {
  case "$1" in
    gr1) echo "--variant gr1" ;;
    top50) echo "--variant gr1 --top-fraction 0.5" ;;
    reinbot) echo "--variant reinbot --reward-mode dense_full" ;;
    advantage) echo "--variant reinbot --reward-mode dense_full --advantage-beta 1 --advantage-warmup 1000" ;;
    value-advantage) echo "--variant reinbot --reward-mode dense_full --rtg-conditioning value --advantage-beta 1 --advantage-warmup 1000" ;;
    # Rows for whole failed episodes: the two-mode study's best, the advantage of the outcome,
    # and the advantage inside filtered data (with its control, ReinboT on that data unweighted).
    sparse-value) echo "--variant reinbot --reward-mode sparse --rtg-conditioning value" ;;
    outcome-advantage) echo "--variant reinbot --reward-mode dense_full --advantage-signal outcome --advantage-beta 1 --advantage-warmup 1000" ;;
    top50-advantage) echo "--variant reinbot --reward-mode dense_full --top-fraction 0.5 --advantage-beta 1 --advantage-warmup 1000" ;;
    top50-reinbot) echo "--variant reinbot --reward-mode dense_full --top-fraction 0.5" ;;
    *) echo "unknown row '$1' (gr1, top50, reinbot, advantage, value-advantage, sparse-value, outcome-advantage, top50-advantage, top50-reinbot)" >&2; exit 2 ;;
  esac
}

server=
stop_server() { if [ -n "$server" ]; then kill -INT "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; server=; fi; }
trap stop_server EXIT
serve() { "$R" serve --checkpoint "$1" --host 127.0.0.1 --port "$PORT" & server=$!; }

collect() {  # collect OUT SEED [extra bridge flags]
  local out=$1 seed=$2; shift 2
  "$PY" "$BRIDGE" collect --out "$out" --tasks "$TASKS" --writer-python "$LEROBOT_VENV/bin/python" \
    --camera none --episodes "$EPISODES" --noise "$NOISE" --bias "$BIAS" --seed "$seed" "$@"
}

for seed in ${SEEDS//,/ }; do
  D="$OUT/seed$seed"
  mkdir -p "$D"
  if [ ! -f "$D/data/meta/info.json" ]; then
    collect "$D/base" "$seed"
    "$R" reward "$D/base" --config "$REWARD"
    "$R" train --dataset "$D/base" --preset tiny --variant gr1 --cameras none --out "$D/weak" \
      --steps "$WEAK_STEPS" --batch "$BATCH" --seed "$seed"
    serve "$D/weak"
    collect "$D/data" "$seed" --policy-port "$PORT" --host 127.0.0.1 \
      --policy-episodes "$WEAK_EPISODES" --policy-noise "$WEAK_NOISE"
    stop_server
    "$R" reward "$D/data" --config "$REWARD" --summary
  fi
  for row in ${ROWS//,/ }; do
    flags=$(row_flags "$row")
    [ -f "$D/$row/metaworld.json" ] && continue
    # shellcheck disable=SC2086
    "$R" train --dataset "$D/data" --preset tiny --cameras none --out "$D/$row" \
      --steps "$STEPS" --batch "$BATCH" --seed "$seed" $flags
    serve "$D/$row"
    "$PY" "$BRIDGE" evaluate --port "$PORT" --host 127.0.0.1 --tasks "$TASKS" --camera none \
      --episodes "$EVAL_EPISODES" --seed "$seed" --out "$D/$row/metaworld.json"
    stop_server
  done
done

"$PY" clients/metaworld/table.py "$OUT" --seeds "$SEEDS" --rows "$ROWS" | tee "$OUT/table.md"
