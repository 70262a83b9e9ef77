//! `launch_docs/install.sh` lays out the ament index so `ros2 run dfps_nav local_planner` and
//! `ros2 launch dfps_nav local_planner.launch.py` find the node, its launch file, config and model.

use std::path::Path;
use std::process::Command;

#[test]
fn node_install_script_lays_out_ament_index() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let prefix = std::env::temp_dir().join(format!("dfps_nav_install_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&prefix);
    let out = Command::new("sh")
        .arg(root.join("launch_docs/install.sh"))
        .args(["--prefix".as_ref(), prefix.as_os_str()])
        // Reuse the binary cargo built for this test run instead of a second release build.
        .args(["--binary", env!("CARGO_BIN_EXE_local_planner")])
        .output()
        .expect("run install.sh");
    assert!(out.status.success(), "install.sh failed: {}", String::from_utf8_lossy(&out.stderr));

    let exe = prefix.join("lib/dfps_nav/local_planner");
    let marker = prefix.join("share/ament_index/resource_index/packages/dfps_nav");
    let share = prefix.join("share/dfps_nav");
    for p in [
        &exe,
        &marker,
        &share.join("package.xml"),
        &share.join("launch/local_planner.launch.py"),
        &share.join("config/local_planner.yaml"),
        &share.join("local_setup.sh"),
    ] {
        assert!(p.is_file(), "missing {}", p.display());
    }
    assert!(share.join("models").is_dir());
    assert!(share.join("rviz/dfps_nav.rviz").is_file() && share.join("foxglove/dfps_nav_layout.json").is_file());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert!(std::fs::metadata(&exe).unwrap().permissions().mode() & 0o111 != 0, "local_planner not executable");
    }
    let pkg = std::fs::read_to_string(share.join("package.xml")).unwrap();
    assert!(pkg.contains("<package format=\"3\">") && pkg.contains("<name>dfps_nav</name>"));
    assert!(pkg.contains("<build_type>ament_cargo</build_type>"));
    let setup = std::fs::read_to_string(share.join("local_setup.sh")).unwrap();
    assert!(setup.contains(&format!("AMENT_PREFIX_PATH=\"{}", prefix.display())));

    // The installed binary runs and rejects a bad parameter with a message naming it, before any DDS.
    let out = Command::new(&exe).args(["--ros-args", "-p", "max_speed:=0.9"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("max_speed") && err.contains("0.9"), "{err}");
    std::fs::remove_dir_all(&prefix).unwrap();
}
