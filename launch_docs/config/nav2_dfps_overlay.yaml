# Nav2 params overlay: run Nav2 without its controller_server and let dfps_nav_local_planner serve
# `follow_path`. Pass it after your normal Nav2 params file (later files override earlier ones), and start
# Nav2 with a launch file that does not start controller_server (see launch_docs/README.md).

# The lifecycle manager must not wait for a controller_server that is not running.
lifecycle_manager_navigation:
  ros__parameters:
    autostart: true
    node_names:
      - smoother_server
      - planner_server
      - behavior_server
      - velocity_smoother
      - collision_monitor
      - bt_navigator
      - waypoint_follower

# bt_navigator's FollowPath BT node calls the `follow_path` action, which this node serves; the
# controller_id / goal_checker_id it sends are accepted and ignored (there is one policy).
bt_navigator:
  ros__parameters:
    # Nav2's default FollowPath server timeout; the node answers goals immediately.
    default_server_timeout: 20

# Nav2's velocity_smoother subscribes `cmd_vel_nav` (the controller's output) and feeds collision_monitor:
# remap the node's cmd_vel there (`-r cmd_vel:=cmd_vel_nav`) to keep both safety stages.
velocity_smoother:
  ros__parameters:
    max_velocity: [0.5, 0.5, 0.0]
    min_velocity: [-0.5, -0.5, 0.0]
    max_accel: [1.0, 1.0, 0.0]
    max_decel: [-1.0, -1.0, 0.0]

dfps_nav_local_planner:
  ros__parameters:
    base_frame: base_link
    odom_frame: odom
    global_frame: map
    # nav2_distro (the FollowPath layout) defaults to the distribution the binary was built for
    # (`--features jazzy` or `--features humble`); set it only to override that.
    # The node replaces controller_server and with it Nav2's progress checker: abort a stuck goal with
    # FAILED_TO_MAKE_PROGRESS after 10 s (Nav2's movement_time_allowance), so the BT backs up, spins, replans.
    progress_timeout: 10.0
    progress_distance: 0.25
    # Before the progress checker gives up, the node can try to get unstuck itself: with stall_escape the
    # robot drives the policy's own samples for 3 s after 5 s within 0.15 m of one spot (SR on `static` in
    # simulation 54.5 % -> 65.5 %, collisions 5.0 % -> 9.0 %; models/MODEL_CARD.md). Off unless you turn it on.
    stall_escape: false
