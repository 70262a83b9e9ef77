#!/usr/bin/env bash
# The fault-injection soak (docs/soak.md): start the local planner node as a process of its own, as
# `ros2 run dfps_nav local_planner` would, then `dfps-nav sim-robot --faults SPEC` against it, which samples the
# node's memory through its PID; finally stop the node with SIGINT and require a clean exit.
#
#   launch_docs/soak.sh SPEC OUT_DIR [extra node parameters name:=value ...]
#
# DFPS_NAV (default: dfps-nav on PATH, else target/release/dfps-nav) is the binary; SOAK_DURATION (s), if set,
# ends the soak then instead of at the schedule's duration_s (faults are injected only within the schedule's
# duration_s; the rest drives fault-free, which shows whether memory settles); ROS_DOMAIN_ID and
# ROS_LOCALHOST_ONLY come from the environment (run it inside `unshare -rn` for a private loopback, see
# docs/soak.md). Exit status: the sim-robot's (non-zero if a criterion failed), or 3 if the node did not exit
# cleanly.
set -euo pipefail
spec=${1:?usage: soak.sh SPEC OUT_DIR [name:=value ...]}
out=${2:?usage: soak.sh SPEC OUT_DIR [name:=value ...]}
shift 2
bin=${DFPS_NAV:-$(command -v dfps-nav || echo target/release/dfps-nav)}
model=${SOAK_MODEL:-models/dfps_nav_plan.safetensors}
mkdir -p "$out"
params=(-p use_sim_time:=true -p enable_stamped_cmd_vel:=true -p xy_goal_tolerance:=0.04 -p "model_path:=$model")
for p in "$@"; do params+=(-p "$p"); done
"$bin" node --ros-args "${params[@]}" >"$out/node.log" 2>&1 &
node=$!
status=0
"$bin" sim-robot --faults "$spec" --node-pid "$node" --model "$model" --out "$out" ${SOAK_DURATION:+--duration "$SOAK_DURATION"} || status=$?
if kill -0 "$node" 2>/dev/null; then
  kill -INT "$node"
  node_status=0
  wait "$node" || node_status=$?
  echo "node exit status: $node_status"
  [ "$node_status" -eq 0 ] || status=3
else
  echo "node exited before the end of the soak"
  status=3
fi
exit "$status"
