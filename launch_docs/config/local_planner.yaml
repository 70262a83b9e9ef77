# Parameters of the DFPS-Nav local planner (node `dfps_nav_local_planner`).
# Every value below is the built-in default; edit what differs on your robot.
# Load with: ros2 run dfps_nav local_planner --ros-args --params-file <this file>
dfps_nav_local_planner:
  ros__parameters:
    # Policy model (.safetensors). Empty: share/dfps_nav/models/dfps_nav_plan.safetensors of the install (the
    # deployment model, trained on the carrot lookahead_distance along the plan; models/MODEL_CARD.md).
    model_path: ""
    # Control loop rate in Hz. The policy was trained at 10 Hz (dt = 0.1 s); other rates change its dynamics.
    control_frequency: 10.0
    # Speed limit in m/s; at most 0.5 (the policy's v_max). Nav2 speed_limit messages lower it further.
    max_speed: 0.5
    # Per-axis acceleration limit in m/s^2; must equal the model's a_max (1.0), which the policy was
    # trained with (the node refuses to start otherwise).
    max_accel: 1.0
    # Distance along the global plan to the local goal fed to the policy, m (at most the model's LiDAR
    # range, 1 m).
    lookahead_distance: 0.8
    # The goal counts as reached within this distance of the path's end, m.
    xy_goal_tolerance: 0.1
    # A scan older than this stops the robot, s. With a 10 Hz loop the zero twist follows within
    # scan_timeout + 0.1 s.
    scan_timeout: 0.2
    # Odometry older than this stops the robot, s.
    odom_timeout: 0.3
    # Every dynamic TF link used (map->odom->base_link) must be at most this old, s. Like scan_timeout: with
    # a 10 Hz loop the zero twist follows within tf_timeout + 0.1 s of the last transform.
    tf_timeout: 0.2
    # Robot radius, m. The model records the radius of the disc it was trained as (agent_radius: 0.05 m for
    # the shipped models). A wider robot needs footprint_inflation: every range is then shortened by
    # robot_radius - agent_radius so it keeps the clearance the policy learned; without it the node refuses
    # to start. Or use a model trained for this radius (launch_docs/README.md, "A policy for your robot's size").
    robot_radius: 0.05
    footprint_inflation: false
    # Frames.
    base_frame: base_link
    odom_frame: odom
    global_frame: map
    # Follow /clock (simulation).
    use_sim_time: false
    # Publish geometry_msgs/TwistStamped on cmd_vel (Nav2 Jazzy's enable_stamped_cmd_vel) instead of Twist.
    enable_stamped_cmd_vel: false
    # follow_path: abort with NO_VALID_CONTROL / TF_ERROR after this long without a valid command, s.
    failure_tolerance: 0.5
    # follow_path: abort with CONTROLLER_TIMED_OUT if the goal is not reached in this time (0 = never), s.
    # A path on plan or goal_pose is given up (the robot stops) after as long.
    goal_timeout: 0.0
    # follow_path: abort with FAILED_TO_MAKE_PROGRESS if, while driving, the distance to the goal has not
    # shrunk by progress_distance for this long (0 = off; Nav2's progress checker uses 10 s), s. A path on
    # plan or goal_pose is given up likewise; replans to the same goal do not restart either clock.
    progress_timeout: 0.0
    # How much closer to the goal counts as progress, m.
    progress_distance: 0.25
    # FollowPath action message layout: jazzy (also iron, kilted, rolling) or humble. Left unset, it is the
    # distribution the binary was built for (`--features jazzy`, the default, or `--features humble`).
    # nav2_distro: jazzy
    # Stall escape. The robot runs the policy's mean, which is deterministic and memoryless: where it halts
    # (or circles in place) it stays. With stall_escape on, once the robot has stayed within stall_radius
    # of one spot for stall_time while driving, it drives the policy's own samples (mean + sigma * noise,
    # the distribution it was trained with) for escape_time, then the mean again. In simulation this lifts
    # the shipped model's success on `static` from 54.5 % to 65.5 % with collisions 5.0 % -> 9.0 %, and on
    # an empty map from 74.5 % to 94.5 % (models/MODEL_CARD.md). Off by default: the commands then never
    # depend on a random number.
    stall_escape: false
    stall_time: 5.0
    stall_radius: 0.15
    escape_time: 3.0
    # Seed of the escape's noise: the same seed and inputs give the same commands.
    escape_seed: 0
    # Drive straight toward each geometry_msgs/PoseStamped on goal_pose (RViz's "2D Goal Pose"; remap
    # goal_pose to change the topic) while no follow_path goal is active: bring-up without Nav2. The local
    # goal is lookahead_distance along the line from the robot to the pose, so the policy steers round
    # what it sees but knows no map. Leave off under Nav2: its bt_navigator takes goal_pose and plans.
    accept_goal_pose: false
    # Seconds between reports on /diagnostics (diagnostic_msgs/DiagnosticArray, one status named
    # "dfps_nav_local_planner: local planner": mode, state, the stop reason as its message, speed,
    # clearance, measured control rate). A change of state (a stop and why) is reported at once, as an
    # ERROR for a stale input, TF or an unusable plan. 0 = no /diagnostics.
    diagnostic_period: 1.0
    # Collision guard (src/planner/guard.rs), after the policy: each command is cut to the nearest velocity
    # that can still stop, braking at guard_decel, guard_margin short of every obstacle the scan shows
    # (v . u_i <= sqrt(h^2 + 2 guard_decel g_i) - h for every beam direction u_i, g_i = max(0, r_i -
    # robot_radius - guard_margin), h = guard_decel dt / 2 for the model's control period dt;
    # with footprint_inflation the ranges are measured from the model's agent_radius disc). Only the component toward
    # an obstacle is cut, so sliding along a wall survives. /diagnostics reports collision_guard: limiting,
    # clear or off. Nav2's collision_monitor can still follow the node (launch_docs/README.md).
    # On by default: in simulation it cut the deployment model's collisions on `static` from 3.3 % to 0 and
    # lost no success (models/MODEL_CARD.md, "Collision guard"). It runs after the motion shield and has the
    # last word.
    collision_guard: true
    # Clearance the guard keeps beyond robot_radius, m: 5 mm of braking overshoot within a control period,
    # the rest for range noise. Wider closes gaps the global plan goes through (the robot parks there):
    # 2 cm cost 5 points of SR on static-noh in simulation. Pad robot_radius for the real footprint.
    guard_margin: 0.01
    # Deceleration the guard's braking distance assumes, m/s^2: at most what the base can brake with
    # (the model's a_max, 1.0, by default).
    guard_decel: 1.0
    # Motion shield (src/planner/shield.rs), between the policy and the guard, fed by the LiDAR tracker
    # (src/planner/tracker.rs): the scan's narrow segments that fit a circle are tracked in odom_frame and a
    # track faster than 0.12 m/s is a moving obstacle, predicted along a straight line. The policy's action
    # is kept while, after it, some recovery (braking, or a dodge at full acceleration) keeps clear of every
    # moving obstacle by shield_margin and of every static return for shield_horizon; otherwise the nearest
    # action that keeps one is sent. /diagnostics reports motion_shield: active, clear or off, and the count
    # of moving obstacles. In simulation it lifts the deployment model on `dynamic` from 73 % to 91 %
    # success (models/MODEL_CARD.md, "Motion shield").
    motion_shield: true
    # Seconds ahead the shield predicts the moving obstacles.
    shield_horizon: 1.5
    # Clearance kept from a moving obstacle beyond touching it, m.
    shield_margin: 0.03
    # RMS distance, m, of an object's returns from the circle fitted through them: set it to your LiDAR's
    # range noise. Too small and a real LiDAR's objects never fit (the shield then sees nothing moving and
    # does nothing); too large and a circle takes in returns of what stands behind it. The node's default,
    # 0.001, is for the simulator's exact LiDAR; 0.01 here, for a typical 2D LiDAR. (In simulation 0.003
    # and 0.01 cost 2 and 3.5 points on `dynamic` against 0.001.)
    tracker_fit_tolerance: 0.01
    # local_plan (nav_msgs/Path in odom_frame), as Nav2 controllers publish it: the policy rolled out this
    # many control periods ahead from the robot's pose and velocity, in the model's own dynamics (dt, v_max,
    # a_max) with the current scan held static and the carrot recomputed along the plan at each step
    # (src/planner/rollout.rs). 0..=100; 0 = no local_plan. received_global_plan and ~/policy_scan are
    # always published (launch_docs/README.md, "Views").
    local_plan_steps: 10
