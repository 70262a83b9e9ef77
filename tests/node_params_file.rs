//! The shipped params files are valid for the node: `launch_docs/config/local_planner.yaml` documents the
//! node's defaults exactly (so editing one value changes only that value; `nav2_distro`, whose default is
//! the build's distribution, is documented in a comment and left unset), except the values it recommends
//! on a robot (`RECOMMENDED`), and the Nav2 overlay's section for the node loads without unknown keys.

use dfps_nav::node::args::RosArgs;
use dfps_nav::node::params::NodeParams;

/// Parameters whose default depends on the cargo features the node was built with.
const BUILD_DEPENDENT: [&str; 1] = ["nav2_distro"];

/// Parameters the file sets away from the built-in default, on purpose: the tracker's fit tolerance is the
/// simulator's exact LiDAR's by default, and the file sets a real 2D LiDAR's range noise.
const RECOMMENDED: [&str; 1] = ["tracker_fit_tolerance"];

#[test]
fn node_params_yaml_matches_defaults_and_overlay_loads() {
    let root = env!("CARGO_MANIFEST_DIR");
    let file = format!("{root}/launch_docs/config/local_planner.yaml");
    let args = RosArgs::parse(["--ros-args", "--params-file", file.as_str()]).unwrap();
    let values = args.resolve_params("dfps_nav_local_planner", "/").unwrap();
    let declared: Vec<&str> = NodeParams::specs().iter().map(|s| s.name).collect();
    let text = std::fs::read_to_string(&file).unwrap();
    for name in &declared {
        if BUILD_DEPENDENT.contains(name) {
            // Its default follows the build (`--features jazzy` / `humble`), so the file names it in a comment
            // and leaves it unset; a value there would be wrong for the other build.
            assert!(!values.contains_key(*name), "local_planner.yaml must leave `{name}` unset");
            assert!(text.contains(&format!("# {name}:")), "local_planner.yaml does not document `{name}`");
            continue;
        }
        assert!(values.contains_key(*name), "local_planner.yaml does not document `{name}`");
    }
    let (p, warnings) = NodeParams::from_values(&values).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!(p.tracker_fit_tolerance == 0.01 && NodeParams::default().tracker_fit_tolerance == 0.001, "see RECOMMENDED");
    let p = NodeParams { tracker_fit_tolerance: NodeParams::default().tracker_fit_tolerance, ..p };
    assert_eq!(p, NodeParams::default(), "local_planner.yaml drifted from the built-in defaults");
    for name in RECOMMENDED {
        assert!(text.contains(&format!("    {name}:")), "{name} is recommended in the file");
    }

    // Overlay: only the node's own section applies to it; a renamed node does not pick it up.
    let overlay = format!("{root}/launch_docs/config/nav2_dfps_overlay.yaml");
    let args = RosArgs::parse(["--ros-args", "--params-file", overlay.as_str(), "-p", "max_speed:=0.3"]).unwrap();
    let (p, warnings) = NodeParams::from_values(&args.resolve_params("dfps_nav_local_planner", "/").unwrap()).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(p.max_speed, 0.3, "-p must override the params file");
    assert!(args.resolve_params("other_name", "/").unwrap().len() == 1);
}
