//! `local_planner`: the DFPS-Nav ROS 2 local planner (`ros2 run dfps_nav local_planner`).
//!
//! Takes the usual ROS arguments (`--ros-args -p …, --params-file …, -r …`); see `launch_docs/README.md`.
//! Built for the robot with `cargo build --release --no-default-features --features jazzy --bin local_planner`.

fn main() -> std::process::ExitCode {
    dfps_nav::node::run::main_with(std::env::args().skip(1).collect(), dfps_nav::node::planner_api::load_planner)
}
