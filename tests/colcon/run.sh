#!/usr/bin/env bash
# `colcon build` of dfps_nav in a fresh ROS 2 workspace installs a runnable node (issue #36).
#
#   bash tests/colcon/run.sh     (called by .ci/run: about 7 min on 2 cores from nothing, 10 s again)
#
# 1. Installs colcon (colcon-common-extensions, colcon-ros-cargo, catkin_pkg) from PyPI into a virtualenv and
#    cargo-ament-build with `cargo install`, both under target/colcon/ and bounded in time. If an install fails
#    for lack of network, the test says SKIPPED and passes; any other failure fails it.
# 2. Parses package.xml as XML and with catkin_pkg (what colcon-ros reads): no error, no warning.
# 3. Lays out a workspace target/colcon/ws with a copy of this checkout (its tracked and untracked, not
#    ignored, files) in src/dfps_nav, and runs the first `colcon build` command of launch_docs/README.md in
#    it, unchanged. It must also be that file's first build command. ws/build/ is kept between runs
#    (cargo's incremental cache); everything else is laid anew. DFPS_COLCON_CLEAN=1 starts from nothing;
#    DFPS_COLCON_CACHE=DIR puts target/colcon/ elsewhere.
# 4. Checks: `colcon list` identifies dfps_nav as ament_cargo; no "Traceback" in colcon's output or logs;
#    install/dfps_nav/lib/dfps_nav holds local_planner only, which answers --help; share/dfps_nav has
#    package.xml, launch/local_planner.launch.py, config/local_planner.yaml and models/dfps_nav.safetensors;
#    `. install/setup.sh` puts the package on AMENT_PREFIX_PATH, where the lookups of `ros2 run` and of the
#    launch file (run against stand-ins for ROS's launch modules) find the executable and the params file;
#    the installed node finds the model by itself and starts (a few seconds of loopback-only DDS, in a
#    private network namespace where `unshare -rn` works); launch_docs/install.sh lays out the same files.
#
# No ROS is installed here, so `ros2 run` / `ros2 launch` themselves are not run.
# The last line is `colcon: N passed, N failed` (`, 1 skipped` when skipped).
set -uo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
cache="${DFPS_COLCON_CACHE:-$root/target/colcon}"
venv="$cache/venv"
tools="$cache/tools"
ws="$cache/ws"
scratch="$cache/scratch"   # outside the workspace, where colcon would find the install.sh tree
t0=$(date +%s)

say() { echo "colcon: $*"; }
elapsed() { echo "$(( $(date +%s) - t0 )) s"; }
skip() {
    say "SKIPPED: $*"
    echo "colcon: 0 passed, 0 failed, 1 skipped"
    exit 0
}
failures=0
ok() { echo "  ok   - $*"; }
bad() { echo "  FAIL - $*"; failures=$((failures + 1)); }
finish() {
    say "total $(elapsed)"
    if [ "$failures" -eq 0 ]; then
        echo "colcon: 1 passed, 0 failed"
        exit 0
    fi
    say "$failures check(s) failed"
    echo "colcon: 0 passed, 1 failed"
    exit 1
}
abort() { bad "$*"; finish; }
# An install log that reads like "no network" (DNS, connection, proxy, timeouts): only then is it a skip.
offline_log() {
    grep -qiE 'resolve host|name resolution|Name or service not known|NewConnectionError|ConnectionError|Connection (refused|reset|timed out)|Network is unreachable|network failure|failed to download|failed to (get|query|fetch|update)|Could not fetch URL|ProxyError|timed out|spurious network' "$1"
}

mkdir -p "$cache"
command -v python3 >/dev/null 2>&1 || skip "no python3 (colcon is a Python program)"
command -v cargo >/dev/null 2>&1 || abort "no cargo on PATH"

# --- 1. tools -----------------------------------------------------------------------------------------
say "tools in $cache"
# Reused when whole: its modules import and its `colcon` script runs (a moved venv's scripts do not).
if ! { "$venv/bin/python" -c 'import colcon_core, colcon_ros_cargo, colcon_cargo, catkin_pkg' \
        && "$venv/bin/colcon" --help; } >/dev/null 2>&1; then
    rm -rf "$venv"
    python3 -m venv "$venv" > "$cache/venv.log" 2>&1 || { cat "$cache/venv.log"; abort "python3 -m venv failed"; }
    # Pinned: the versions this test was written against.
    timeout 600 "$venv/bin/python" -m pip install -q --disable-pip-version-check --timeout 30 --retries 2 \
        'colcon-common-extensions==0.3.0' 'colcon-cargo==0.2.0' 'colcon-ros-cargo==0.2.0' 'catkin_pkg>=1.0' \
        > "$cache/pip.log" 2>&1
    rc=$?
    if [ "$rc" -ne 0 ]; then
        tail -n 20 "$cache/pip.log"
        if [ "$rc" -eq 124 ] || offline_log "$cache/pip.log"; then
            rm -rf "$venv"
            skip "colcon could not be installed from PyPI (no network?)"
        fi
        abort "pip install of colcon failed (rc $rc)"
    fi
    say "installed colcon from PyPI ($(elapsed))"
fi
if ! [ -x "$tools/bin/cargo-ament-build" ]; then
    timeout 900 cargo install -q --locked --root "$tools" cargo-ament-build --version 0.1.11 \
        > "$cache/cargo-install.log" 2>&1
    rc=$?
    if [ "$rc" -ne 0 ]; then
        tail -n 20 "$cache/cargo-install.log"
        if [ "$rc" -eq 124 ] || offline_log "$cache/cargo-install.log"; then
            skip "cargo-ament-build could not be installed with cargo install (no network?)"
        fi
        abort "cargo install cargo-ament-build failed (rc $rc)"
    fi
    say "installed cargo-ament-build with cargo install ($(elapsed))"
fi
export PATH="$tools/bin:$venv/bin:$PATH"
cargo ament-build --help >/dev/null 2>&1 || abort "cargo ament-build --help fails"
say "$("$venv/bin/python" -c 'import importlib.metadata as m
print(", ".join(p + " " + m.version(p) for p in ("colcon-core", "colcon-cargo", "colcon-ros-cargo", "catkin_pkg")))'), $(cargo install --list --root "$tools" | grep -m1 '^cargo-ament-build' | tr -d :)"

# --- 2. package.xml -----------------------------------------------------------------------------------
if out=$("$venv/bin/python" - "$root/package.xml" 2>&1 <<'PY'
import sys
import xml.dom.minidom
from catkin_pkg.package import parse_package

path = sys.argv[1]
xml.dom.minidom.parse(path)  # well-formed XML (a comment holding "--" is not)
warnings = []
pkg = parse_package(path, warnings=warnings)
pkg.validate(warnings=warnings)
assert pkg.package_format == 3, pkg.package_format
assert pkg.name == "dfps_nav", pkg.name
assert pkg.get_build_type() == "ament_cargo", pkg.get_build_type()
assert not warnings, warnings
print(f"{pkg.name} {pkg.version}, format {pkg.package_format}, build type {pkg.get_build_type()}")
PY
); then ok "package.xml parses (xml.dom.minidom, catkin_pkg, no warnings): $out"; else bad "package.xml: $out"; fi

# --- 3. the documented command ------------------------------------------------------------------------
readme="$root/launch_docs/README.md"
# Lines inside ```sh fences, in order; the first that builds or installs must be the colcon build.
code=$(awk '/^```/ { inside = !inside; next } inside' "$readme")
cmd=$(printf '%s\n' "$code" | grep -m1 -E '^[[:space:]]*colcon build ' || true)
first=$(printf '%s\n' "$code" | grep -m1 -E '(colcon|cargo) build|install\.sh' || true)
[ -n "$cmd" ] || abort "no 'colcon build' line in a code block of launch_docs/README.md"
if [ "$first" = "$cmd" ]; then ok "the first build command of launch_docs/README.md is the colcon build"
else bad "the first build command of launch_docs/README.md is '$first', not the colcon build"; fi
case "$cmd" in *"--packages-select dfps_nav"*) ;; *) bad "the colcon command does not select dfps_nav: $cmd" ;; esac
say "documented command: $cmd"

if [ "${DFPS_COLCON_CLEAN:-0}" = 1 ]; then rm -rf "$ws"; fi
mkdir -p "$ws"
# A fresh workspace but for build/ (cargo's cache): the package source, install/, log/ and .cargo/ anew.
(cd "$ws" && rm -rf src install log .cargo colcon_*.out traceback_files.out)
rm -rf "$scratch" && mkdir -p "$scratch"
mkdir -p "$ws/src/dfps_nav"
if git -C "$root" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    (cd "$root" && git ls-files -z --cached --others --exclude-standard \
        | while IFS= read -r -d '' f; do [ -e "$f" ] && printf '%s\0' "$f"; done \
        | tar --null -T - -cf -) | tar -xf - -C "$ws/src/dfps_nav" || abort "copying the checkout failed"
else
    tar -C "$root" --exclude=./target --exclude=./.git -cf - . | tar -xf - -C "$ws/src/dfps_nav" \
        || abort "copying the checkout failed"
fi

cd "$ws" || abort "no $ws"
colcon list > colcon_list.out 2>&1
if grep -qE '^dfps_nav[[:space:]]+src/dfps_nav[[:space:]]+\(ament_cargo\)' colcon_list.out; then
    ok "colcon list: $(grep -E '^dfps_nav' colcon_list.out | tr '\t' ' ')"
else
    cat colcon_list.out
    bad "colcon list does not identify src/dfps_nav as an ament_cargo package"
fi

say "building ($(elapsed))"
tb=$(date +%s)
timeout 2400 bash -c "$cmd" > colcon_build.out 2>&1
rc=$?
say "colcon build: rc $rc in $(( $(date +%s) - tb )) s"
if [ "$rc" -eq 0 ]; then ok "colcon build succeeded"; else
    tail -n 40 colcon_build.out
    tail -n 60 log/latest_build/dfps_nav/stdout_stderr.log 2>/dev/null
    abort "colcon build failed (rc $rc)"
fi
if grep -rl 'Traceback' colcon_list.out colcon_build.out log/ > traceback_files.out 2>/dev/null; then
    bad "a Traceback in colcon's output or logs: $(tr '\n' ' ' < traceback_files.out)"
    grep -r -A12 'Traceback' colcon_list.out colcon_build.out log/ | head -n 40
else
    ok "no Traceback in colcon's output and logs (package identification included)"
fi

# --- 4. the install -----------------------------------------------------------------------------------
prefix="$ws/install/dfps_nav"
exe="$prefix/lib/dfps_nav/local_planner"
share="$prefix/share/dfps_nav"
if [ -x "$exe" ]; then ok "installed executable lib/dfps_nav/local_planner"; else bad "no executable $exe"; fi
libs=$(ls "$prefix/lib/dfps_nav" 2>/dev/null | tr '\n' ' ')
if [ "$libs" = "local_planner " ]; then ok "lib/dfps_nav holds local_planner only (no workstation binary)"
else bad "lib/dfps_nav holds: $libs"; fi
if help=$("$exe" --help 2>&1) && printf '%s' "$help" | grep -q 'ros2 run dfps_nav local_planner' \
    && printf '%s' "$help" | grep -q 'max_speed'; then
    ok "local_planner --help: $(printf '%s\n' "$help" | head -n 1)"
else
    bad "local_planner --help failed: $(printf '%s\n' "$help" | head -n 5)"
fi
# The robot build: the release profile, the node's features, none of the trainer's or the bag reader's crates.
fp="$ws/build/dfps_nav/release/.fingerprint"
extra=$(ls "$fp" 2>/dev/null | grep -E '^(rayon|indicatif|plotters|toml|rusqlite|mcap)-' | sed 's/-[^-]*$//' | sort -u | tr '\n' ' ')
if [ -d "$fp" ] && [ -z "$extra" ]; then ok "release build without the workstation's crates (rayon, indicatif, plotters, toml, rusqlite, mcap)"
else bad "the release build (${fp}) has workstation crates: ${extra:-no .fingerprint}"; fi
for f in package.xml launch/local_planner.launch.py config/local_planner.yaml rviz/dfps_nav.rviz foxglove/dfps_nav_layout.json models/dfps_nav.safetensors models/dfps_nav_plan.safetensors; do
    if [ -f "$share/$f" ]; then ok "share/dfps_nav/$f"; else bad "missing share/dfps_nav/$f"; fi
done
if cmp -s "$share/models/dfps_nav_plan.safetensors" "$root/models/dfps_nav_plan.safetensors"; then ok "the installed default model is models/dfps_nav_plan.safetensors"
else bad "share/dfps_nav/models/dfps_nav_plan.safetensors differs from models/dfps_nav_plan.safetensors"; fi
if [ -f "$prefix/share/ament_index/resource_index/packages/dfps_nav" ]; then ok "ament index marker"
else bad "no share/ament_index/resource_index/packages/dfps_nav"; fi

# `. install/setup.sh`, then what `ros2 run dfps_nav local_planner` does: the first prefix of
# AMENT_PREFIX_PATH with the package's marker, its lib/dfps_nav/local_planner.
amp=$(env -u AMENT_PREFIX_PATH sh -c '. "$1/install/setup.sh" >/dev/null && printf %s "${AMENT_PREFIX_PATH:-}"' sh "$ws")
found=""
IFS=: read -r -a prefixes <<< "$amp"
for p in "${prefixes[@]}"; do
    if [ -f "$p/share/ament_index/resource_index/packages/dfps_nav" ]; then found="$p/lib/dfps_nav/local_planner"; break; fi
done
if [ -n "$found" ] && [ -x "$found" ] && "$found" --help >/dev/null 2>&1; then
    ok "after . install/setup.sh, the ros2 run lookup finds ${found#"$ws"/}"
else
    bad "after . install/setup.sh (AMENT_PREFIX_PATH=$amp) the ros2 run lookup finds no local_planner"
fi

# The launch file, run against stand-ins for ament_index_python, launch and launch_ros: it must name the
# installed package and executable and default to the installed params file.
stubs="$scratch/stubs"
mkdir -p "$stubs/ament_index_python" "$stubs/launch" "$stubs/launch_ros"
cat > "$stubs"/ament_index_python/packages.py <<'PY'
import os
def get_package_share_directory(name):
    # as ament_index_python: the first prefix of AMENT_PREFIX_PATH whose index lists the package
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and os.path.isfile(os.path.join(prefix, "share", "ament_index", "resource_index", "packages", name)):
            return os.path.join(prefix, "share", name)
    raise LookupError(name)
PY
cat > "$stubs"/launch/__init__.py <<'PY'
class LaunchDescription:
    def __init__(self, entities):
        self.entities = entities
PY
cat > "$stubs"/launch/actions.py <<'PY'
class DeclareLaunchArgument:
    def __init__(self, name, default_value=None, description=""):
        self.name, self.default_value = name, default_value
PY
cat > "$stubs"/launch/substitutions.py <<'PY'
class LaunchConfiguration:
    def __init__(self, name):
        self.name = name
PY
cat > "$stubs"/launch_ros/actions.py <<'PY'
class Node:
    def __init__(self, **kw):
        self.kw = kw
PY
: > "$stubs/ament_index_python/__init__.py"
: > "$stubs/launch_ros/__init__.py"
if out=$(AMENT_PREFIX_PATH="$amp" PYTHONPATH="$stubs" python3 - "$share/launch/local_planner.launch.py" 2>&1 <<'PY'
import os, runpy, sys
ld = runpy.run_path(sys.argv[1])["generate_launch_description"]()
args = {e.name: e.default_value for e in ld.entities if hasattr(e, "default_value")}
nodes = [e.kw for e in ld.entities if hasattr(e, "kw")]
assert len(nodes) == 1, nodes
assert (nodes[0]["package"], nodes[0]["executable"]) == ("dfps_nav", "local_planner"), nodes[0]
params = args["params_file"]
assert os.path.isfile(params), params
print(params)
PY
); then ok "the launch file's default params_file is the installed ${out#"$ws"/}"; else bad "launch file: $out"; fi

# The installed node, started as `ros2 run` would and from a directory without models/: it must find
# share/dfps_nav/models/dfps_nav_plan.safetensors by itself and come up (DDS on loopback only), then stop on SIGINT.
node_run=(env AMENT_PREFIX_PATH="$amp" ROS_LOCALHOST_ONLY=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=79
    timeout --preserve-status -s INT -k 5 6 "${found:-$exe}")
if command -v unshare >/dev/null 2>&1 && command -v ip >/dev/null 2>&1 \
    && unshare -rn sh -c 'ip link set lo up && ip link set lo multicast on' >/dev/null 2>&1; then
    (cd / && unshare -rn sh -c 'ip link set lo up && ip link set lo multicast on && exec "$@"' sh "${node_run[@]}") \
        > "$scratch/node.out" 2>&1
else
    (cd / && "${node_run[@]}") > "$scratch/node.out" 2>&1
fi
rc=$?
if [ "$rc" -eq 0 ] && grep -q ' on domain 79 ' "$scratch/node.out" && ! grep -q 'ERROR' "$scratch/node.out"; then
    ok "the installed node loads the installed model and starts: $(grep -m1 ' on domain 79 ' "$scratch/node.out" | sed 's/^.*\] //')"
else
    bad "the installed node did not start cleanly (rc $rc): $(tail -n 5 "$scratch/node.out")"
fi

# launch_docs/install.sh (no colcon) must lay out the same files from the same list.
if sh "$ws/src/dfps_nav/launch_docs/install.sh" --binary "$exe" --prefix "$scratch/install_sh/dfps_nav" > "$scratch/install_sh.out" 2>&1; then
    other="$scratch/install_sh/dfps_nav"
    same=1
    for d in lib/dfps_nav share/ament_index/resource_index/packages/dfps_nav share/dfps_nav/package.xml \
        share/dfps_nav/launch share/dfps_nav/config share/dfps_nav/models; do
        diff -r "$prefix/$d" "$other/$d" > /dev/null 2>&1 || { same=0; bad "install.sh and colcon differ in $d"; }
    done
    # share/dfps_nav's entries, less each tool's own environment scripts (colcon: hook/, package.*,
    # local_setup.*, and rust/, the crate's source; install.sh: local_setup.sh).
    a=$(ls "$share" | grep -vE '^(hook|rust|package\.(bash|dsv|ps1|sh|zsh)|local_setup\..*)$' | tr '\n' ' ')
    b=$(ls "$other/share/dfps_nav" | grep -vE '^local_setup\.sh$' | tr '\n' ' ')
    [ "$a" = "$b" ] || { same=0; bad "share/dfps_nav: colcon installs '$a', install.sh '$b'"; }
    [ "$same" = 1 ] && ok "launch_docs/install.sh lays out the same files (share/dfps_nav: $a)"
else
    cat "$scratch/install_sh.out"
    bad "launch_docs/install.sh --binary failed"
fi

finish
