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
# Lays out what `ros2 run` / `ros2 launch` look for:
#   DIR/lib/dfps_nav/local_planner
#   DIR/share/ament_index/resource_index/packages/dfps_nav
#   DIR/share/dfps_nav/{package.xml,launch/,config/,models/}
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
        -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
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

share="$prefix/share/dfps_nav"
mkdir -p "$prefix/lib/dfps_nav" "$prefix/share/ament_index/resource_index/packages" \
    "$share/launch" "$share/config" "$share/models"
cp "$binary" "$prefix/lib/dfps_nav/local_planner"
chmod 755 "$prefix/lib/dfps_nav/local_planner"
# The ament index marker: an empty file named after the package.
: > "$prefix/share/ament_index/resource_index/packages/dfps_nav"
cp "$here/package.xml" "$share/package.xml"
cp "$here"/launch_docs/launch/*.launch.py "$share/launch/"
cp "$here"/launch_docs/config/*.yaml "$share/config/"
found_model=0
if [ -d "$here/models" ]; then
    for m in "$here"/models/*.safetensors; do
        [ -e "$m" ] || continue
        cp "$m" "$share/models/"
        found_model=1
    done
fi
[ "$found_model" = 1 ] || echo "install.sh: warning: no models/*.safetensors to install; set model_path" >&2
cat > "$share/local_setup.sh" <<SETUP
# Source to make dfps_nav visible to ros2 run / ros2 launch.
export AMENT_PREFIX_PATH="$prefix\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}"
SETUP
echo "installed dfps_nav into $prefix"
