#!/usr/bin/env bash
# Baselines and the ceiling (issue #33): the sampling MPC (`--controller mppi`, the policy's inputs) under both
# goal protocols, the privileged oracle (`--controller oracle`), and the learned policies, on the same 200
# episodes (seed 777) of every scenario and the empty map. Writes results/baselines/json/*.json and
# results/baselines/README.md.
#   bash results/baselines/run.sh            # all rows (about 20 minutes on 2 cores)
#   ROWS="oracle" bash results/baselines/run.sh   # only some rows; the page is rebuilt from every JSON present
#   (the decision costs, json/bench.*.json, are re-measured on a full run or with BENCH=1)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=target/release/dfps-nav
[ -x "$bin" ] || cargo build --release
out=results/baselines/json
mkdir -p "$out"
episodes=${EPISODES:-200}
seed=${SEED:-777}
rows=${ROWS:-"oracle mppi-direct mppi-plan policy-direct policy-plan"}
for row in $rows; do
  case $row in
    oracle) args=(--controller oracle) ;;
    mppi-direct) args=(--controller mppi --goal direct) ;;
    mppi-plan) args=(--controller mppi --goal plan) ;;
    policy-direct) args=(--model models/dfps_nav.safetensors) ;;
    policy-plan) [ -f models/dfps_nav_plan.safetensors ] || continue; args=(--model models/dfps_nav_plan.safetensors) ;;
    *) echo "unknown row $row" >&2; exit 2 ;;
  esac
  for sc in static dynamic static-noh dynamic-noh empty; do
    if [ "$sc" = empty ]; then s=(--scenario static --sim-config configs/sim/empty.toml); else s=(--scenario "$sc"); fi
    "$bin" eval "${args[@]}" "${s[@]}" --episodes "$episodes" --seed "$seed" --json > "$out/$row.$sc.json"
    echo "$row $sc: $(python3 -c "import json,sys; d=json.load(open('$out/$row.$sc.json')); print(d['sr'], d['cr'])")"
  done
done
if [ -z "${ROWS:-}" ] || [ -n "${BENCH:-}" ]; then
  for c in policy mppi oracle; do
    "$bin" bench controller --controller "$c" --model models/dfps_nav_plan.safetensors --decisions 2000 --json > "$out/bench.$c.json"
  done
fi
python3 results/baselines/report.py "$out" > results/baselines/README.md
echo "wrote results/baselines/README.md"
