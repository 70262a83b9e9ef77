#!/usr/bin/env bash
# The robot node's dependency set (crate names) must equal tests/robot_deps.txt: the trainer's additions must not
# reach the robot build. `--write` regenerates the list after a deliberate change.
set -euo pipefail
cd "$(dirname "$0")/.."
now=$(cargo tree -p dfps_nav --no-default-features --features jazzy -e normal --prefix none \
  | sed 's/ (\*)$//; s/ (proc-macro)$//' | awk '{print $1}' | sort -u)
if [ "${1:-}" = "--write" ]; then
  { grep '^#' tests/robot_deps.txt; echo "$now"; } > tests/robot_deps.txt.new && mv tests/robot_deps.txt.new tests/robot_deps.txt
  exit 0
fi
if ! diff <(grep -v '^#' tests/robot_deps.txt) <(echo "$now"); then
  echo "robot_deps: the robot build's crates changed (< committed, > now); if intended: bash tests/robot_deps.sh --write"
  echo "robot_deps: 0 passed, 1 failed"
  exit 1
fi
echo "robot_deps: 1 passed, 0 failed"
