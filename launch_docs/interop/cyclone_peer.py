#!/usr/bin/env python3
"""Drive the local planner from a Cyclone DDS peer, the DDS most ROS 2 robots run (rmw_cyclonedds_cpp).

A wire-compatibility check against a DDS implementation other than the node's own RustDDS. This script
speaks ROS 2 exactly as rmw_cyclonedds does: topics are DDS topics `rt/<name>` of type
`<pkg>::msg::dds_::<Type>_` in XCDR1; a service is a request topic `rq/<name>Request` and a reply topic
`rr/<name>Reply` whose samples start with rmw_cyclonedds's request header (the client's 64-bit id and a
sequence number, echoed in the reply). Two scenarios:

* `drive` (default): publish a 360-beam scan in free space, odometry, /tf, a latched /tf_static and a 2 m
  straight plan on `plan`; pass when `cmd_vel` (read with ROS's default reliable QoS) arrives at 10 +- 1 Hz,
  never exceeds 0.5 m/s and points toward the goal.
* `follow_path`: what Nav2's bt_navigator and `ros2 param` do. Call the node's `get_parameters`,
  `list_parameters`, `describe_parameters` and `set_parameters` services (a change must be refused); send
  a `follow_path` goal and move a simulated robot by the commands until the action SUCCEEDS at the goal;
  send a second goal, cancel it, and pass when it ends CANCELED and the commands drop to zero. The
  action's status topic, read with rcl_action's QoS, must match, show each goal EXECUTING then SUCCEEDED
  or CANCELED, and reach a late joiner. Jazzy's FollowPath layout, or Humble's with
  CYCLONE_PEER_NAV2_DISTRO=humble (start the node with `-p nav2_distro:=humble` then).

    pip install cyclonedds        # the C library comes inside the wheel
    export ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
    local_planner &               # or: dfps-nav node
    python3 launch_docs/interop/cyclone_peer.py [drive|follow_path]

RMW_IMPLEMENTATION=rmw_cyclonedds_cpp tells the node to use Cyclone's service layout; topics need nothing.
Exit status 0 on pass, 1 on fail (with the reason), 2 when cyclonedds is not installed.
"""
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field

# ROS_LOCALHOST_ONLY=1, as rmw_cyclonedds honours it: loopback only, multicast on (must be set before
# the C library creates its domain).
if os.environ.get("ROS_LOCALHOST_ONLY") == "1" and "CYCLONEDDS_URI" not in os.environ:
    os.environ["CYCLONEDDS_URI"] = (
        "<CycloneDDS><Domain><General><Interfaces>"
        '<NetworkInterface name="lo" multicast="true"/>'
        "</Interfaces></General></Domain></CycloneDDS>"
    )

try:
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import annotations as annotate
    from cyclonedds.idl.types import array, float32, float64, int8, int32, int64, sequence, uint8, uint16, uint32, uint64
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError:
    print("cyclone_peer.py: the cyclonedds Python package is missing (pip install cyclonedds)", file=sys.stderr)
    sys.exit(2)


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
@annotate.final
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename=ros("geometry_msgs", "PoseStamped")):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
@annotate.final
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
@annotate.final
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
@annotate.final
class Odometry(IdlStruct, typename=ros("nav_msgs", "Odometry")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
@annotate.final
class Path(IdlStruct, typename=ros("nav_msgs", "Path")):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
@annotate.final
class LaserScan(IdlStruct, typename=ros("sensor_msgs", "LaserScan")):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)



@dataclass
@annotate.final
class KeyValue(IdlStruct, typename=ros("diagnostic_msgs", "KeyValue")):
    key: str = ""
    value: str = ""


@dataclass
@annotate.final
class DiagnosticStatus(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticStatus")):
    level: uint8 = 0  # `byte` in the .msg: an octet, as rosidl maps it
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
@annotate.final
class DiagnosticArray(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticArray")):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


def ros_if(pkg, kind, name):
    """The DDS type name of an action or service part, e.g. `nav2_msgs::action::dds_::FollowPath_Goal_`."""
    return f"{pkg}::{kind}::dds_::{name}_"


@dataclass
@annotate.final
class UUID(IdlStruct, typename=ros("unique_identifier_msgs", "UUID")):
    uuid: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
@annotate.final
class Empty(IdlStruct, typename=ros("std_msgs", "Empty")):
    structure_needs_at_least_one_member: uint8 = 0


@dataclass
@annotate.final
class FollowPathGoal(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_Goal")):
    """Jazzy's layout (the node's default `nav2_distro`); Humble has no `progress_checker_id`."""

    path: Path = field(default_factory=Path)
    controller_id: str = ""
    goal_checker_id: str = ""
    progress_checker_id: str = ""


@dataclass
@annotate.final
class FollowPathResult(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_Result")):
    result: Empty = field(default_factory=Empty)
    error_code: uint16 = 0
    error_msg: str = ""


@dataclass
@annotate.final
class FollowPathFeedback(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_Feedback")):
    distance_to_goal: float32 = 0.0
    speed: float32 = 0.0


@dataclass
@annotate.final
class FeedbackMessage(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_FeedbackMessage")):
    goal_id: UUID = field(default_factory=UUID)
    feedback: FollowPathFeedback = field(default_factory=FollowPathFeedback)


@dataclass
@annotate.final
class GoalInfo(IdlStruct, typename=ros("action_msgs", "GoalInfo")):
    goal_id: UUID = field(default_factory=UUID)
    stamp: Time = field(default_factory=Time)


@dataclass
@annotate.final
class GoalStatus(IdlStruct, typename=ros("action_msgs", "GoalStatus")):
    goal_info: GoalInfo = field(default_factory=GoalInfo)
    status: int8 = 0


@dataclass
@annotate.final
class GoalStatusArray(IdlStruct, typename=ros("action_msgs", "GoalStatusArray")):
    status_list: sequence[GoalStatus] = field(default_factory=list)


# Requests and replies. `guid` and `seq` are rmw_cyclonedds's `cdds_request_header_t` (uint64 client id,
# int64 sequence number), serialised in front of the ROS request in the same CDR stream; the server copies
# both into its reply and the client keeps only replies carrying its own id.


@dataclass
@annotate.final
class SendGoalRequest(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_SendGoal_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    goal_id: UUID = field(default_factory=UUID)
    goal: FollowPathGoal = field(default_factory=FollowPathGoal)


@dataclass
@annotate.final
class SendGoalResponse(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_SendGoal_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    accepted: bool = False
    stamp: Time = field(default_factory=Time)


@dataclass
@annotate.final
class GetResultRequest(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_GetResult_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    goal_id: UUID = field(default_factory=UUID)


@dataclass
@annotate.final
class GetResultResponse(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_GetResult_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    status: int8 = 0
    result: FollowPathResult = field(default_factory=FollowPathResult)


# Humble's layout of the same types: no `progress_checker_id`, and a result with no error code.


@dataclass
@annotate.final
class FollowPathGoalHumble(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_Goal")):
    path: Path = field(default_factory=Path)
    controller_id: str = ""
    goal_checker_id: str = ""


@dataclass
@annotate.final
class FollowPathResultHumble(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_Result")):
    result: Empty = field(default_factory=Empty)


@dataclass
@annotate.final
class SendGoalRequestHumble(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_SendGoal_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    goal_id: UUID = field(default_factory=UUID)
    goal: FollowPathGoalHumble = field(default_factory=FollowPathGoalHumble)


@dataclass
@annotate.final
class GetResultResponseHumble(IdlStruct, typename=ros_if("nav2_msgs", "action", "FollowPath_GetResult_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    status: int8 = 0
    result: FollowPathResultHumble = field(default_factory=FollowPathResultHumble)


@dataclass
@annotate.final
class CancelGoalRequest(IdlStruct, typename=ros_if("action_msgs", "srv", "CancelGoal_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    goal_info: GoalInfo = field(default_factory=GoalInfo)


@dataclass
@annotate.final
class CancelGoalResponse(IdlStruct, typename=ros_if("action_msgs", "srv", "CancelGoal_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    return_code: int8 = 0
    goals_canceling: sequence[GoalInfo] = field(default_factory=list)


@dataclass
@annotate.final
class ParameterValue(IdlStruct, typename=ros("rcl_interfaces", "ParameterValue")):
    type: uint8 = 0
    bool_value: bool = False
    integer_value: int64 = 0
    double_value: float64 = 0.0
    string_value: str = ""
    byte_array_value: sequence[uint8] = field(default_factory=list)
    bool_array_value: sequence[bool] = field(default_factory=list)
    integer_array_value: sequence[int64] = field(default_factory=list)
    double_array_value: sequence[float64] = field(default_factory=list)
    string_array_value: sequence[str] = field(default_factory=list)


@dataclass
@annotate.final
class GetParametersRequest(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "GetParameters_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    names: sequence[str] = field(default_factory=list)


@dataclass
@annotate.final
class GetParametersResponse(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "GetParameters_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    values: sequence[ParameterValue] = field(default_factory=list)


@dataclass
@annotate.final
class ListParametersRequest(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "ListParameters_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    prefixes: sequence[str] = field(default_factory=list)
    depth: uint64 = 0


@dataclass
@annotate.final
class ListParametersResult(IdlStruct, typename=ros("rcl_interfaces", "ListParametersResult")):
    names: sequence[str] = field(default_factory=list)
    prefixes: sequence[str] = field(default_factory=list)


@dataclass
@annotate.final
class ListParametersResponse(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "ListParameters_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    result: ListParametersResult = field(default_factory=ListParametersResult)


@dataclass
@annotate.final
class FloatingPointRange(IdlStruct, typename=ros("rcl_interfaces", "FloatingPointRange")):
    from_value: float64 = 0.0
    to_value: float64 = 0.0
    step: float64 = 0.0


@dataclass
@annotate.final
class IntegerRange(IdlStruct, typename=ros("rcl_interfaces", "IntegerRange")):
    from_value: int64 = 0
    to_value: int64 = 0
    step: uint64 = 0


@dataclass
@annotate.final
class ParameterDescriptor(IdlStruct, typename=ros("rcl_interfaces", "ParameterDescriptor")):
    name: str = ""
    type: uint8 = 0
    description: str = ""
    additional_constraints: str = ""
    read_only: bool = False
    dynamic_typing: bool = False
    floating_point_range: sequence[FloatingPointRange, 1] = field(default_factory=list)
    integer_range: sequence[IntegerRange, 1] = field(default_factory=list)


@dataclass
@annotate.final
class DescribeParametersRequest(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "DescribeParameters_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    names: sequence[str] = field(default_factory=list)


@dataclass
@annotate.final
class DescribeParametersResponse(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "DescribeParameters_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    descriptors: sequence[ParameterDescriptor] = field(default_factory=list)


@dataclass
@annotate.final
class Parameter(IdlStruct, typename=ros("rcl_interfaces", "Parameter")):
    name: str = ""
    value: ParameterValue = field(default_factory=ParameterValue)


@dataclass
@annotate.final
class SetParametersResult(IdlStruct, typename=ros("rcl_interfaces", "SetParametersResult")):
    successful: bool = False
    reason: str = ""


@dataclass
@annotate.final
class SetParametersRequest(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "SetParameters_Request")):
    guid: uint64 = 0
    seq: int64 = 0
    parameters: sequence[Parameter] = field(default_factory=list)


@dataclass
@annotate.final
class SetParametersResponse(IdlStruct, typename=ros_if("rcl_interfaces", "srv", "SetParameters_Response")):
    guid: uint64 = 0
    seq: int64 = 0
    results: sequence[SetParametersResult] = field(default_factory=list)


# action_msgs/GoalStatus codes and rcl_interfaces/ParameterType.PARAMETER_DOUBLE
EXECUTING, CANCELING, SUCCEEDED, CANCELED, PARAMETER_DOUBLE = 2, 3, 4, 5, 3


XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)  # what rmw_cyclonedds writes


def qos(reliable, latched=False, depth=10):
    rel = Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)) if reliable else Policy.Reliability.BestEffort
    dur = Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile
    return Qos(rel, dur, Policy.History.KeepLast(depth), XCDR1)


def stamp(t):
    return Time(sec=int(t), nanosec=int((t % 1.0) * 1e9))


def tf(parent, child, x, y, t):
    return TransformStamped(Header(stamp(t), parent), child, Transform(Vector3(x, y, 0.0), Quaternion()))


def straight_plan(x0, x1, n=41):
    now = stamp(time.time())
    return Path(
        Header(now, "map"),
        [PoseStamped(Header(now, "map"), Pose(Point(x0 + (x1 - x0) * i / (n - 1), 0.0, 0.0))) for i in range(n)],
    )


class World:
    """The robot's side of the wire: scan, odometry and TF at 10 Hz, `cmd_vel` read back.

    With `moving`, a holonomic robot follows the last command (map = odom, laser at the base origin), so
    the node's goal checks see the robot arrive; without, it stays at the origin."""

    def __init__(self, dp, moving):
        def writer(name, ty, q):
            return DataWriter(dp, Topic(dp, "rt/" + name, ty, qos=q), qos=q)

        self.scan_w = writer("scan", LaserScan, qos(False, depth=5))
        self.odom_w = writer("odom", Odometry, qos(True))
        self.tf_w = writer("tf", TFMessage, qos(True, depth=100))
        self.plan_w = writer("plan", Path, qos(True, depth=1))
        cmd_q = qos(True)
        self.cmd_r = DataReader(dp, Topic(dp, "rt/cmd_vel", Twist, qos=cmd_q), qos=cmd_q)
        tf_static_w = writer("tf_static", TFMessage, qos(True, latched=True, depth=1))
        tf_static_w.write(TFMessage([tf("base_link", "laser", 0.0, 0.0, time.time())]))
        self._keep = tf_static_w  # a latched writer must outlive the samples it keeps for late joiners
        self.moving = moving
        self.watched = []  # (reader, sink): readers taken every 5 ms, into sink as (arrival time, sample)
        self.x = self.y = self.vx = self.vy = 0.0
        self.cmds = []  # (arrival time, vx, vy)

    def publish(self, now):
        n = 360
        self.scan_w.write(
            LaserScan(
                Header(stamp(now), "laser"),
                -math.pi, math.pi - 2 * math.pi / n, 2 * math.pi / n, 0.0, 0.1, 0.1, 12.0,
                [5.0] * n, [],
            )
        )
        odom = Odometry(Header(stamp(now), "odom"), "base_link")
        odom.pose.pose.position = Point(self.x, self.y, 0.0)
        odom.twist.twist.linear = Vector3(self.vx, self.vy, 0.0)
        self.odom_w.write(odom)
        self.tf_w.write(TFMessage([tf("map", "odom", 0.0, 0.0, now), tf("odom", "base_link", self.x, self.y, now)]))

    def run(self, secs, until=lambda: False, on_tick=lambda k: None):
        """Publish at 10 Hz and collect commands for `secs`, or until `until()` holds; True if it did."""
        t_end = time.time() + secs
        k = 0
        last = time.time()
        while time.time() < t_end:
            now = time.time()
            on_tick(k)
            self.publish(now)
            k += 1
            while time.time() < now + 0.1:
                for s in self.cmd_r.take(N=100):
                    self.cmds.append((time.time(), s.linear.x, s.linear.y))
                    if self.moving:
                        self.vx, self.vy = s.linear.x, s.linear.y
                for reader, sink in self.watched:
                    sink.extend((time.time(), s) for s in reader.take(N=100))
                t = time.time()
                if self.moving:
                    self.x += self.vx * (t - last)
                    self.y += self.vy * (t - last)
                last = t
                if until():
                    return True
                time.sleep(0.005)
        return False

    def cmds_after(self, t):
        return [c for c in self.cmds if c[0] > t]


class ServiceClient:
    """A ROS 2 service client laid out as rmw_cyclonedds_cpp lays one out (see the module doc)."""

    def __init__(self, dp, name, request, reply):
        q = qos(True)
        self.request = request
        self.w = DataWriter(dp, Topic(dp, f"rq/{name}Request", request, qos=q), qos=q)
        self.r = DataReader(dp, Topic(dp, f"rr/{name}Reply", reply, qos=q), qos=q)
        self.name = name
        self.guid = random.getrandbits(63) | 1
        self.seq = 0
        self.replies = {}

    def matched(self):
        return bool(self.w.get_matched_subscriptions()) and bool(self.r.get_matched_publications())

    def send(self, **fields):
        self.seq += 1
        self.w.write(self.request(guid=self.guid, seq=self.seq, **fields))
        return self.seq

    def reply(self, seq):
        for s in self.r.take(N=100):
            if s.guid == self.guid:  # as rmw_cyclonedds: replies to other clients are not ours
                self.replies[s.seq] = s
        return self.replies.pop(seq, None)


def drive(dp, domain, secs):
    world = World(dp, moving=False)
    diag_q = qos(True)
    diag_r = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray, qos=diag_q), qos=diag_q)
    reports = []  # (arrival time, DiagnosticArray)
    world.watched.append((diag_r, reports))
    plan = straight_plan(0.0, 2.0)
    # the plan, once a second (a late-matching node still gets one)
    world.run(secs, on_tick=lambda k: world.plan_w.write(plan) if k % 10 == 0 else None)
    driving = [c for c in world.cmds if abs(c[1]) + abs(c[2]) > 1e-6]
    if len(driving) < 10:
        print(f"FAIL: {len(world.cmds)} cmd_vel received, {len(driving)} non-zero; is the node on domain {domain}?")
        return 1
    span = driving[-1][0] - driving[0][0]
    rate = (len(driving) - 1) / span if span > 0 else 0.0
    vmax = max(math.hypot(c[1], c[2]) for c in driving)
    toward = sum(1 for c in driving if c[1] > 0) / len(driving)
    print(
        f"cyclone peer: {len(driving)} driving cmd_vel over {span:.1f} s = {rate:.2f} Hz, "
        f"max speed {vmax:.3f} m/s, {100 * toward:.0f}% toward the goal (+x)"
    )
    ok = 9.0 <= rate <= 11.0 and vmax <= 0.5 + 1e-6 and toward >= 0.9
    # /diagnostics, decoded by Cyclone with ROS's type: the node says it is driving, at level OK.
    states = [
        (st.level, dict((kv.key, kv.value) for kv in st.values).get("state"))
        for _, arr in reports
        for st in arr.status
        if st.name.endswith(": local planner")
    ]
    print(f"cyclone peer: {len(reports)} /diagnostics reports, (level, state): {sorted(set(states))}")
    if (0, "driving") not in states:
        print("FAIL: no /diagnostics report of level OK with state driving")
        ok = False
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


class Failed(Exception):
    pass


def check(ok, what):
    if not ok:
        raise Failed(what)


def follow_path(dp, domain, node, distro):
    world = World(dp, moving=True)
    action = "follow_path/_action/"
    humble = distro == "humble"
    send_goal = ServiceClient(dp, action + "send_goal", SendGoalRequestHumble if humble else SendGoalRequest, SendGoalResponse)
    get_result = ServiceClient(dp, action + "get_result", GetResultRequest, GetResultResponseHumble if humble else GetResultResponse)
    new_goal = FollowPathGoalHumble if humble else FollowPathGoal
    cancel = ServiceClient(dp, action + "cancel_goal", CancelGoalRequest, CancelGoalResponse)
    get_params = ServiceClient(dp, node + "/get_parameters", GetParametersRequest, GetParametersResponse)
    list_params = ServiceClient(dp, node + "/list_parameters", ListParametersRequest, ListParametersResponse)
    describe = ServiceClient(dp, node + "/describe_parameters", DescribeParametersRequest, DescribeParametersResponse)
    set_params = ServiceClient(dp, node + "/set_parameters", SetParametersRequest, SetParametersResponse)
    fb_q = qos(True, depth=500)  # keep every feedback message of a goal
    feedback_r = DataReader(dp, Topic(dp, "rt/" + action + "feedback", FeedbackMessage, qos=fb_q), qos=fb_q)
    # The status topic with rcl_action's own QoS (reliable, transient local, keep last 1). rclcpp's action
    # client counts this topic's and the feedback topic's publishers before it calls the server ready, so
    # bt_navigator never sends a goal to a server whose status writer does not match this reader.
    status_q = qos(True, latched=True, depth=1)
    status_r = DataReader(dp, Topic(dp, "rt/" + action + "status", GoalStatusArray, qos=status_q), qos=status_q)
    statuses = []  # (arrival time, GoalStatusArray)
    world.watched.append((status_r, statuses))
    clients = [send_goal, get_result, cancel, get_params, list_params, describe, set_params]

    sensors = [world.scan_w, world.odom_w, world.tf_w]

    def unmatched():
        """Names of our endpoints that have not yet matched the node's."""
        missing = [c.name for c in clients if not c.matched()]
        missing += [t for t, r in (("feedback", feedback_r), ("status", status_r)) if not r.get_matched_publications()]
        missing += [w.topic.name for w in sensors if not w.get_matched_subscriptions()]
        return missing

    if not world.run(20.0, until=lambda: not unmatched()):
        raise Failed(f"services or action topics not matched within 20 s: {unmatched()}; is the node on domain {domain}?")
    # Matched here does not mean matched at the node: its reply writers are volatile, so a reply written
    # before the node has discovered our reply reader is lost. rmw_cyclonedds and rmw_fastrtps servers wait
    # for the client's reader before replying; ros2-client's do not, so give the node's discovery a second.
    world.run(1.0)

    def status_codes(goal_id):
        """The goal's status in each status message that lists it, repeats collapsed."""
        codes = []
        for _, arr in statuses:
            for st in arr.status_list:
                if list(st.goal_info.goal_id.uuid) == list(goal_id.uuid) and (not codes or codes[-1] != st.status):
                    codes.append(st.status)
        return codes

    def await_reply(client, seq, timeout):
        box = []

        def arrived():
            reply = client.reply(seq)
            if reply is not None:
                box.append(reply)
            return bool(box)

        world.run(timeout, until=arrived)
        return box[0] if box else None

    def call(client, timeout=5.0, retry=False, **fields):
        reply = await_reply(client, client.send(**fields), timeout)
        if reply is None and retry:
            # Idempotent parameter requests only: a reply the node wrote before its reply writer had matched
            # our reader is lost (ros2-client servers do not wait for the match, see above); once in about ten
            # loaded CI runs that happened seconds after matching. Ask again, and say so.
            print(f"cyclone peer: no reply from {client.name} within {timeout} s; asking once more")
            reply = await_reply(client, client.send(**fields), timeout)
        check(reply is not None, f"no reply from {client.name} within {timeout} s")
        return reply

    def goal(x_end):
        goal_id = UUID(list(random.randbytes(16)))
        plan = straight_plan(world.x, x_end)
        reply = call(send_goal, goal_id=goal_id, goal=new_goal(plan))
        check(reply.accepted, f"goal to x = {x_end} rejected")
        return goal_id, get_result.send(goal_id=goal_id)

    # Goal 1: 1 m straight ahead; drive until the action succeeds.
    goal_id, result_seq = goal(1.0)
    t0 = time.time()
    res = await_reply(get_result, result_seq, 20.0)
    check(res is not None, f"goal 1: no result within 20 s; robot at ({world.x:.2f}, {world.y:.2f}), "
          f"{len(world.cmds_after(t0))} cmd_vel since the goal, last {world.cmds[-1:]}")
    t_done = time.time()
    fb = [m.feedback for m in feedback_r.take(N=1000) if list(m.goal_id.uuid) == list(goal_id.uuid)]
    err1 = math.hypot(world.x - 1.0, world.y)
    error = "" if humble else f", error {res.result.error_code} {res.result.error_msg!r}"
    check(res.status == SUCCEEDED and (humble or res.result.error_code == 0), f"goal 1 ended with status {res.status}{error}")
    check(len(fb) >= 5 and fb[0].distance_to_goal > fb[-1].distance_to_goal,
          f"goal 1 feedback: {[round(f.distance_to_goal, 2) for f in fb]}")
    world.run(1.0)
    moving_after = [c for c in world.cmds_after(t_done + 0.3) if c[1] or c[2]]
    last = world.cmds[-1]
    check(not moving_after and not (last[1] or last[2]),
          f"{len(moving_after)} non-zero cmd_vel later than 0.3 s after success, last {last}")
    codes1 = status_codes(goal_id)
    check(EXECUTING in codes1 and codes1[-1] == SUCCEEDED, f"goal 1 on the status topic: {codes1}, not EXECUTING .. SUCCEEDED")
    print(f"cyclone peer: goal 1 SUCCEEDED after {t_done - t0:.1f} s, {err1:.3f} m from the goal, "
          f"{len(fb)} feedback messages (distance {fb[0].distance_to_goal:.2f} -> {fb[-1].distance_to_goal:.2f} m); "
          f"status topic {codes1}")
    goal1_id = goal_id

    # Goal 2: 1.5 m further; cancel it while the robot drives.
    goal_id, result_seq = goal(world.x + 1.5)
    t_goal = time.time()
    world.run(1.5)
    driving = [c for c in world.cmds_after(t_goal) if c[1] > 0.05]
    check(len(driving) >= 5, f"goal 2: only {len(driving)} driving commands in 1.5 s")
    t_cancel = time.time()
    reply = await_reply(cancel, cancel.send(goal_info=GoalInfo(goal_id, Time())), 5.0)
    if reply is None:
        # The reply, not the cancel, can be lost the same way as a parameter reply (see `call`); once in a
        # loaded clean-clone CI run it was. Ask again: if the first request got through, the goal is
        # canceling or terminated by now and the node refuses a second cancel (ros2-client answers
        # ERROR_REJECTED; ERROR_UNKNOWN_GOAL_ID or ERROR_GOAL_TERMINATED would mean the same); the result and
        # the commands below still show whether the cancel worked.
        print("cyclone peer: no reply from follow_path/_action/cancel_goal within 5.0 s; asking once more")
        reply = call(cancel, goal_info=GoalInfo(goal_id, Time()))
        canceled_before = reply.return_code in (1, 2, 3)
    else:
        canceled_before = False
    canceling = [list(g.goal_id.uuid) for g in reply.goals_canceling]
    check(canceled_before or (reply.return_code == 0 and list(goal_id.uuid) in canceling),
          f"cancel answered return_code {reply.return_code}, canceling {len(canceling)} goals")
    res = await_reply(get_result, result_seq, 5.0)
    check(res is not None, "goal 2: no result within 5 s of the cancel")
    check(res.status == CANCELED, f"goal 2 ended with status {res.status}, not CANCELED")
    world.run(1.0)
    # The node publishes a zero twist when it stops (and then stays quiet, as Nav2's controller does).
    after = world.cmds_after(t_cancel)
    stops = [c for c in after if not (c[1] or c[2])]
    moving_late = [c for c in world.cmds_after(t_cancel + 0.3) if c[1] or c[2]]
    check(stops and stops[0][0] <= t_cancel + 0.3 and not moving_late and not (after[-1][1] or after[-1][2]),
          f"after the cancel: first zero cmd_vel at +{stops[0][0] - t_cancel if stops else float('nan'):.2f} s, "
          f"{len(moving_late)} non-zero later than 0.3 s")
    codes2 = status_codes(goal_id)
    check(EXECUTING in codes2 and codes2[-1] == CANCELED, f"goal 2 on the status topic: {codes2}, not EXECUTING .. CANCELED")
    print(f"cyclone peer: goal 2 CANCELED after {t_cancel - t_goal:.1f} s of driving; "
          f"zero cmd_vel {stops[0][0] - t_cancel:.2f} s after the cancel request, none moving after; "
          f"status topic {codes2}")
    # A late joiner (a new bt_navigator) gets the latest status array at once: the writer is transient local.
    late_r = DataReader(dp, Topic(dp, "rt/" + action + "status", GoalStatusArray, qos=status_q), qos=status_q)
    late = []
    world.watched.append((late_r, late))
    world.run(3.0, until=lambda: bool(late))
    check(late, "a late-joining status reader got no GoalStatusArray within 3 s (is the status writer transient local?)")
    listed_ids = [list(st.goal_info.goal_id.uuid) for st in late[-1][1].status_list]
    print(f"cyclone peer: a late status reader got {len(listed_ids)} goals "
          f"(goal 1 listed: {list(goal1_id.uuid) in listed_ids}, goal 2 listed: {list(goal_id.uuid) in listed_ids})")
    # ros2 param get / list (after the action: a failure here must not hide one there)
    names = ["max_speed", "control_frequency", "xy_goal_tolerance"]
    values = call(get_params, retry=True, names=names).values
    check(len(values) == 3 and all(v.type == PARAMETER_DOUBLE for v in values), f"get_parameters {names}: {values}")
    max_speed, freq, tol = (v.double_value for v in values)
    check(max_speed == 0.5 and freq == 10.0 and 0.0 < tol < 1.0, f"parameter values {max_speed} {freq} {tol}")
    listed = call(list_params, retry=True, prefixes=[], depth=0).result.names
    check({"model_path", "max_speed", "use_sim_time", "stall_escape"} <= set(listed), f"list_parameters gave {listed}")
    desc = call(describe, retry=True, names=["max_speed"]).descriptors
    check(len(desc) == 1 and desc[0].type == PARAMETER_DOUBLE and desc[0].read_only and "m/s" in desc[0].description,
          f"describe_parameters max_speed: {desc}")
    change = Parameter("max_speed", ParameterValue(type=PARAMETER_DOUBLE, double_value=0.3))
    refused = call(set_params, retry=True, parameters=[change]).results
    check(len(refused) == 1 and not refused[0].successful and "restart" in refused[0].reason,
          f"set_parameters max_speed:=0.3 answered {refused}")
    print(f"cyclone peer: get_parameters max_speed={max_speed} control_frequency={freq} "
          f"xy_goal_tolerance={tol}; list_parameters gave {len(listed)} names; "
          f"describe: {desc[0].description!r}; set max_speed:=0.3 refused: {refused[0].reason!r}")

    check(err1 <= tol + 0.05, f"goal 1 succeeded {err1:.3f} m from the goal (xy_goal_tolerance {tol})")
    return 0


def discovery_types(gid_len):
    """rmw_dds_common's graph messages with `gid_len`-byte GIDs: 24 up to Humble, 16 from Iron on."""

    @dataclass
    @annotate.final
    class Gid(IdlStruct, typename=ros("rmw_dds_common", "Gid")):
        data: array[uint8, gid_len] = field(default_factory=lambda: [0] * gid_len)

    @dataclass
    @annotate.final
    class NodeEntitiesInfo(IdlStruct, typename=ros("rmw_dds_common", "NodeEntitiesInfo")):
        node_namespace: str = ""
        node_name: str = ""
        reader_gid_seq: sequence[Gid] = field(default_factory=list)
        writer_gid_seq: sequence[Gid] = field(default_factory=list)

    @dataclass
    @annotate.final
    class ParticipantEntitiesInfo(IdlStruct, typename=ros("rmw_dds_common", "ParticipantEntitiesInfo")):
        gid: Gid = field(default_factory=Gid)
        node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)

    return ParticipantEntitiesInfo


def graph(dp, domain, node, distro):
    """What `ros2 node list` / `ros2 node info` read: the node must be listed on `ros_discovery_info` in the
    distro's GID layout, on its own participant, owning its `cmd_vel` writer and its `scan` reader."""
    gid_len = 24 if distro == "humble" else 16
    q = qos(True, latched=True, depth=10)
    info_r = DataReader(dp, Topic(dp, "ros_discovery_info", discovery_types(gid_len), qos=q), qos=q)
    pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
    subs = BuiltinDataReader(dp, BuiltinTopicDcpsSubscription)
    infos, writers, readers = [], {}, {}
    found = None
    t_end = time.time() + 15.0
    while time.time() < t_end and found is None:
        try:
            infos += info_r.take(N=100)
        except Exception as e:  # a sample in another layout does not deserialise
            raise Failed(f"ros_discovery_info sample not in the {distro} layout ({gid_len}-byte GIDs): {e}")
        for s in pubs.take(N=100):
            writers[s.topic_name] = s
        for s in subs.take(N=100):
            readers[s.topic_name] = s
        for info in infos:
            for n in info.node_entities_info_seq:
                if n.node_name == node and n.node_namespace == "/" and "rt/cmd_vel" in writers and "rt/scan" in readers:
                    found = (info, n)
        time.sleep(0.05)
    listed = sorted({f"{n.node_namespace} {n.node_name}" for i in infos for n in i.node_entities_info_seq})
    check(found is not None, f"node /{node} not on ros_discovery_info within 15 s ({len(infos)} samples in the "
          f"{distro} layout, nodes {listed}; cmd_vel writer seen: {'rt/cmd_vel' in writers})")
    info, n = found
    cmd_w, scan_r = writers["rt/cmd_vel"], readers["rt/scan"]
    part = bytes(info.gid.data)
    check(part[:16] == cmd_w.participant_key.bytes and not any(part[16:]),
          f"participant gid {part.hex()} is not the cmd_vel writer's participant {cmd_w.participant_key}")
    writer_gids = {bytes(g.data)[:16] for g in n.writer_gid_seq}
    reader_gids = {bytes(g.data)[:16] for g in n.reader_gid_seq}
    check(cmd_w.key.bytes in writer_gids, f"the cmd_vel writer {cmd_w.key} is not among the node's {len(writer_gids)} writers")
    check(scan_r.key.bytes in reader_gids, f"the scan reader {scan_r.key} is not among the node's {len(reader_gids)} readers")
    print(f"cyclone peer: ros_discovery_info ({gid_len}-byte GIDs) lists /{node} on participant {part[:12].hex()} "
          f"with {len(reader_gids)} readers and {len(writer_gids)} writers, its cmd_vel writer and scan reader among them")


def main():
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    scenario = sys.argv[1] if len(sys.argv) > 1 else "drive"
    dp = DomainParticipant(domain)
    if scenario == "drive":
        return drive(dp, domain, float(os.environ.get("CYCLONE_PEER_SECS", "8")))
    if scenario in ("follow_path", "graph"):
        try:
            distro = os.environ.get("CYCLONE_PEER_NAV2_DISTRO", "jazzy")
            run = follow_path if scenario == "follow_path" else graph
            run(dp, domain, os.environ.get("CYCLONE_PEER_NODE", "dfps_nav_local_planner"), distro)
        except Failed as e:
            print(f"FAIL: {e}")
            return 1
        print("PASS")
        return 0
    print(f"cyclone_peer.py: unknown scenario {scenario!r} (drive, follow_path or graph)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
