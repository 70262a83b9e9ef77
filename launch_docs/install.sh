#!/usr/bin/env sh
# Install dfps_nav as a ROS 2 package (ament layout) without colcon:
#
#   launch_docs/install.sh [--prefix DIR] [--distro jazzy|humble] [--target TRIPLE] [--binary PATH]
#
#   --prefix DIR     install prefix (default: ./install/dfps_nav, the colcon "isolated" layout)
#   --distro D       the robot's ROS 2: jazzy (also iron, kilted, rolling) or humble (default: $ROS_DISTRO
#                    when it is humble, else jazzy); it selects the cargo feature of the same name
#   --target TRIPLE  cross-compile, e.g. aarch64-unknown-linux-gnu for the Jetson Orin Nano
#   --binary PATH    install this local_planner binary instead of building one
#
# Lays out what `ros2 run` / `ros2 launch` look for, as `colcon build` (cargo-ament-build) does:
#   DIR/lib/dfps_nav/local_planner
#   DIR/share/ament_index/resource_index/packages/dfps_nav
#   DIR/share/dfps_nav/package.xml
#   DIR/share/dfps_nav/{launch/,config/,rviz/,foxglove/,models/}   the directories of install_to_share in Cargo.toml
#   DIR/share/dfps_nav/local_setup.sh   (adds DIR to AMENT_PREFIX_PATH)
# then: . DIR/share/dfps_nav/local_setup.sh && ros2 run dfps_nav local_planner
set -eu

here=$(cd "$(dirname "$0")/.." && pwd)
prefix="$here/install/dfps_nav"
target=""
binary=""
distro=""
while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) prefix="$2"; shift 2 ;;
        --distro) distro="$2"; shift 2 ;;
        --target) target="$2"; shift 2 ;;
        --binary) binary="$2"; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ -z "$distro" ]; then
    if [ "${ROS_DISTRO:-}" = humble ]; then distro=humble; else distro=jazzy; fi
fi
case "$distro" in
    humble) feature=humble ;;
    jazzy|iron|kilted|rolling) feature=jazzy ;;
    *) echo "install.sh: --distro '$distro' is not one of jazzy, iron, kilted, rolling, humble" >&2; exit 2 ;;
esac

if [ -z "$binary" ]; then
    # The robot build: only the node's dependencies, none of the trainer's.
    echo "install.sh: building local_planner for ROS 2 $distro (--features $feature)"
    if [ -n "$target" ]; then
        cargo build --manifest-path "$here/Cargo.toml" --release --no-default-features --features "$feature" \
            --bin local_planner --target "$target"
        binary="$here/target/$target/release/local_planner"
    else
        cargo build --manifest-path "$here/Cargo.toml" --release --no-default-features --features "$feature" \
            --bin local_planner
        binary="$here/target/release/local_planner"
    fi
fi
[ -x "$binary" ] || { echo "install.sh: $binary is not an executable; build it first or pass --binary" >&2; exit 1; }

# What goes under share/dfps_nav/: `install_to_share = [...]` of [package.metadata.ros] in Cargo.toml, the one
# list both this script and cargo-ament-build (colcon build) install; each directory is copied whole to
# share/dfps_nav/<its last component>/, as cargo-ament-build copies it.
share_dirs=$(sed -n 's/^install_to_share[[:space:]]*=[[:space:]]*\[\(.*\)\][[:space:]]*$/\1/p' "$here/Cargo.toml" \
    | tr ',' '\n' | sed -n 's/^[[:space:]]*"\([^"]*\)"[[:space:]]*$/\1/p')
[ -n "$share_dirs" ] || { echo "install.sh: no install_to_share = [...] line in $here/Cargo.toml" >&2; exit 1; }

share="$prefix/share/dfps_nav"
mkdir -p "$prefix/lib/dfps_nav" "$prefix/share/ament_index/resource_index/packages" "$share"
cp "$binary" "$prefix/lib/dfps_nav/local_planner"
chmod 755 "$prefix/lib/dfps_nav/local_planner"
# The ament index marker: an empty file named after the package.
: > "$prefix/share/ament_index/resource_index/packages/dfps_nav"
cp "$here/package.xml" "$share/package.xml"
for d in $share_dirs; do
    [ -d "$here/$d" ] || { echo "install.sh: install_to_share entry '$d' is not a directory of $here" >&2; exit 1; }
    cp -RL "$here/$d" "$share/"
done
[ -f "$share/models/dfps_nav_plan.safetensors" ] \
    || echo "install.sh: warning: no models/dfps_nav_plan.safetensors installed; set model_path" >&2
cat > "$share/local_setup.sh" <<SETUP
# Source to make dfps_nav visible to ros2 run / ros2 launch.
export AMENT_PREFIX_PATH="$prefix\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}"
SETUP
echo "installed dfps_nav into $prefix"
