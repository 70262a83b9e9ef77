#!/usr/bin/env python3
"""Drive the local planner from a Cyclone DDS peer, the DDS most ROS 2 robots run (rmw_cyclonedds_cpp).

A wire-compatibility check against a DDS implementation other than the node's own RustDDS: this script
publishes ROS 2 topics exactly as rmw_cyclonedds does (DDS topic `rt/<name>`, type
`<pkg>::msg::dds_::<Type>_`, XCDR1 data) -- a 360-beam scan in free space, odometry, /tf, a latched
/tf_static and a 2 m straight plan -- and subscribes to `cmd_vel` with ROS's default reliable QoS. It passes
when the node's commands arrive at 10 +- 1 Hz, never exceed 0.5 m/s and point toward the goal.

    pip install cyclonedds        # the C library comes inside the wheel
    ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 local_planner &      # or: dfps-nav node
    ROS_DOMAIN_ID=42 ROS_LOCALHOST_ONLY=1 python3 launch_docs/interop/cyclone_peer.py

Exit status 0 on pass, 1 on fail (with the reason), 2 when cyclonedds is not installed.
"""
import math
import os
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
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import annotations as annotate
    from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint32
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


XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)  # what rmw_cyclonedds writes


def qos(reliable, latched=False, depth=10):
    rel = Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)) if reliable else Policy.Reliability.BestEffort
    dur = Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile
    return Qos(rel, dur, Policy.History.KeepLast(depth), XCDR1)


def stamp(t):
    return Time(sec=int(t), nanosec=int((t % 1.0) * 1e9))


def tf(parent, child, x, t):
    return TransformStamped(Header(stamp(t), parent), child, Transform(Vector3(x, 0.0, 0.0), Quaternion()))


def main():
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    secs = float(os.environ.get("CYCLONE_PEER_SECS", "8"))
    dp = DomainParticipant(domain)

    def writer(name, ty, q):
        return DataWriter(dp, Topic(dp, "rt/" + name, ty, qos=q), qos=q)

    scan_w = writer("scan", LaserScan, qos(False, depth=5))
    odom_w = writer("odom", Odometry, qos(True))
    tf_w = writer("tf", TFMessage, qos(True, depth=100))
    tf_static_w = writer("tf_static", TFMessage, qos(True, latched=True, depth=1))
    plan_w = writer("plan", Path, qos(True, depth=1))
    cmd_q = qos(True)
    cmd_r = DataReader(dp, Topic(dp, "rt/cmd_vel", Twist, qos=cmd_q), qos=cmd_q)

    tf_static_w.write(TFMessage([tf("base_link", "laser", 0.0, time.time())]))
    goal = 2.0
    plan = Path(
        Header(stamp(time.time()), "map"),
        [PoseStamped(Header(stamp(time.time()), "map"), Pose(Point(0.05 * i, 0.0, 0.0))) for i in range(41)],
    )
    cmds = []  # (arrival time, vx, vy)
    t_end = time.time() + secs
    k = 0
    while time.time() < t_end:
        now = time.time()
        if k % 10 == 0:  # the plan, once a second (a late-matching node still gets one)
            plan_w.write(plan)
        n = 360
        scan_w.write(
            LaserScan(
                Header(stamp(now), "laser"),
                -math.pi, math.pi - 2 * math.pi / n, 2 * math.pi / n, 0.0, 0.1, 0.1, 12.0,
                [5.0] * n, [],
            )
        )
        odom_w.write(Odometry(Header(stamp(now), "odom"), "base_link"))
        tf_w.write(TFMessage([tf("map", "odom", 0.0, now), tf("odom", "base_link", 0.0, now)]))
        k += 1
        while time.time() < now + 0.1:
            for s in cmd_r.take(N=100):
                cmds.append((time.time(), s.linear.x, s.linear.y))
            time.sleep(0.005)

    driving = [c for c in cmds if abs(c[1]) + abs(c[2]) > 1e-6]
    if len(driving) < 10:
        print(f"FAIL: {len(cmds)} cmd_vel received, {len(driving)} non-zero; is the node on domain {domain}?")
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
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
