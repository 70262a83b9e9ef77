#!/bin/sh
# Per-thread CPU and wake-ups of a running process, e.g. the local planner on the robot:
#   launch_docs/node_threads.sh "$(pgrep -f local_planner)" 30
# CPU is the scheduler's nanosecond account (/proc/PID/task/*/schedstat); wake-ups are voluntary context
# switches (each is one sleep and one wake). Linux only; needs nothing but a POSIX shell and awk.
set -eu
pid=${1:?usage: node_threads.sh PID [SECONDS]}
secs=${2:-20}
[ -d "/proc/$pid/task" ] || { echo "node_threads.sh: no process $pid" >&2; exit 1; }
snap() {
    for t in /proc/"$pid"/task/*; do
        name=$(tr ' ' '_' < "$t/comm")
        ns=$(cut -d' ' -f1 "$t/schedstat")
        vcs=$(awk '/^voluntary_ctxt_switches/ {print $2}' "$t/status")
        echo "${t##*/} $name $ns $vcs"
    done | sort
}
a=$(mktemp); b=$(mktemp)
trap 'rm -f "$a" "$b"' EXIT
snap > "$a"
sleep "$secs"
[ -d "/proc/$pid/task" ] || { echo "node_threads.sh: process $pid exited during the window" >&2; exit 1; }
snap > "$b"
join "$a" "$b" | awk -v secs="$secs" '
    { ms = ($6 - $3) / 1e6; total += ms; wk += ($7 - $4)
      printf "%-8s %-16s %8.1f ms CPU (%5.2f %% of one core) %6.1f wake-ups/s\n", $1, $2, ms, ms / secs / 10, ($7 - $4) / secs }
    END { printf "all threads: %.2f %% of one core, %.1f wake-ups/s over %s s\n", total / secs / 10, wk / secs, secs }'
