#!/usr/bin/env python3
"""A ROS 2 subscriber stand-in on Eclipse Cyclone DDS (PyPI `cyclonedds`), for the tests of
`dtn-robot ros2-bridge` (robot-runtime/tests/ros2_bridge_cyclonedds.rs) and `dreamtonav send
--ros2` (host-planner/tests/send_ros2.rs).

The ROS 2 message types are declared here the way rosidl generates them for DDS (`@final`
structs in the .msg field order, under the rmw type names `pkg::msg::dds_::Type_`) and read
from the rmw topic names (`rt/...`), with rclcpp's default QoS (reliable, volatile; the plan
transient local). Cyclone deserializes them itself, so a difference in type name, layout or QoS
from `dtn-robot ros2-bridge`'s RustDDS endpoints shows as no match or as wrong values.

Usage: ros2_cyclone_listen.py DOMAIN SECONDS [--plan-topic TOPIC] [--only-plan]. Prints `READY`
when its readers exist and `SUMMARY <json>` at the end: samples per topic and the last sample of
each, decoded. The plan is read from TOPIC (default /dreamtonav/plan); with --only-plan nothing
else is read and it ends a second after a plan arrives.
Run with CYCLONEDDS_URI restricting Cyclone to the loopback interface.
"""

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl as idl
import cyclonedds.idl.annotations as annotate
import cyclonedds.idl.types as types
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


def ros(name):
    pkg, typ = name.split("/")
    return f"{pkg}.msg.dds_.{typ}_"


@dataclass
@annotate.final
class Time(idl.IdlStruct, typename=ros("builtin_interfaces/Time")):
    sec: types.int32
    nanosec: types.uint32


@dataclass
@annotate.final
class Header(idl.IdlStruct, typename=ros("std_msgs/Header")):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class Point(idl.IdlStruct, typename=ros("geometry_msgs/Point")):
    x: types.float64
    y: types.float64
    z: types.float64


@dataclass
@annotate.final
class Quaternion(idl.IdlStruct, typename=ros("geometry_msgs/Quaternion")):
    x: types.float64
    y: types.float64
    z: types.float64
    w: types.float64


@dataclass
@annotate.final
class Vector3(idl.IdlStruct, typename=ros("geometry_msgs/Vector3")):
    x: types.float64
    y: types.float64
    z: types.float64


@dataclass
@annotate.final
class Pose(idl.IdlStruct, typename=ros("geometry_msgs/Pose")):
    position: Point
    orientation: Quaternion


@dataclass
@annotate.final
class PoseStamped(idl.IdlStruct, typename=ros("geometry_msgs/PoseStamped")):
    header: Header
    pose: Pose


@dataclass
@annotate.final
class Path(idl.IdlStruct, typename=ros("nav_msgs/Path")):
    header: Header
    poses: types.sequence[PoseStamped]


@dataclass
@annotate.final
class Twist(idl.IdlStruct, typename=ros("geometry_msgs/Twist")):
    linear: Vector3
    angular: Vector3


@dataclass
@annotate.final
class PoseWithCovariance(idl.IdlStruct, typename=ros("geometry_msgs/PoseWithCovariance")):
    pose: Pose
    covariance: types.array[types.float64, 36]


@dataclass
@annotate.final
class TwistWithCovariance(idl.IdlStruct, typename=ros("geometry_msgs/TwistWithCovariance")):
    twist: Twist
    covariance: types.array[types.float64, 36]


@dataclass
@annotate.final
class Odometry(idl.IdlStruct, typename=ros("nav_msgs/Odometry")):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
@annotate.final
class Transform(idl.IdlStruct, typename=ros("geometry_msgs/Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
@annotate.final
class TransformStamped(idl.IdlStruct, typename=ros("geometry_msgs/TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
@annotate.final
class TFMessage(idl.IdlStruct, typename=ros("tf2_msgs/TFMessage")):
    transforms: types.sequence[TransformStamped]


@dataclass
@annotate.final
class DriverStatus(idl.IdlStruct, typename=ros("dreamtonav_msgs/DriverStatus")):
    header: Header
    state: types.uint8
    state_name: str
    faults: types.uint32
    faults_text: str
    commands_received: types.uint64
    watchdog_stops: types.uint64
    frames_sent: types.uint64
    frames_received: types.uint64
    io_errors: types.uint64
    battery_v: types.float32


@dataclass
@annotate.final
class FollowerStatus(idl.IdlStruct, typename=ros("dreamtonav_msgs/FollowerStatus")):
    header: Header
    state: types.uint8
    state_name: str
    has_plan: bool
    plan_id: types.uint32
    faults: types.uint32
    faults_text: str
    pose: Pose
    progress: types.float32
    tracking_error_m: types.float32
    speed_m_s: types.float32
    yaw_rate_rad_s: types.float32
    commands_sent: types.uint64
    overruns: types.uint64


TOPICS = {
    "/dreamtonav/plan": Path, "/odom": Odometry, "/tf": TFMessage, "/cmd_vel": Twist,
    "/dreamtonav/driver_status": DriverStatus, "/dreamtonav/follower_status": FollowerStatus,
}


def summary(topic, m):
    if topic == "/dreamtonav/plan":
        yaw = [2.0 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in m.poses]
        return {"frame": m.header.frame_id, "points": [[p.pose.position.x, p.pose.position.y] for p in m.poses],
                "yaw": yaw, "stamp_sec": m.header.stamp.sec, "pose_frames": sorted({p.header.frame_id for p in m.poses})}
    if topic == "/odom":
        return {"frame": m.header.frame_id, "child": m.child_frame_id, "x": m.pose.pose.position.x, "y": m.pose.pose.position.y,
                "vx": m.twist.twist.linear.x, "wz": m.twist.twist.angular.z, "stamp_sec": m.header.stamp.sec}
    if topic == "/tf":
        t = m.transforms[0]
        return {"parent": t.header.frame_id, "child": t.child_frame_id, "x": t.transform.translation.x}
    if topic == "/cmd_vel":
        return {"vx": m.linear.x, "wz": m.angular.z}
    if topic == "/dreamtonav/driver_status":
        return {"state": m.state_name, "commands_received": m.commands_received, "battery_v": m.battery_v}
    return {"state": m.state_name, "plan_id": m.plan_id, "has_plan": m.has_plan, "progress": m.progress}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("domain", type=int)
    ap.add_argument("seconds", type=float)
    ap.add_argument("--plan-topic", default="/dreamtonav/plan")
    ap.add_argument("--only-plan", action="store_true")
    a = ap.parse_args()
    domain, seconds = a.domain, a.seconds
    dp = DomainParticipant(domain)
    readers = {}
    for topic, cls in TOPICS.items():
        if a.only_plan and topic != "/dreamtonav/plan":
            continue
        name = a.plan_topic if topic == "/dreamtonav/plan" else topic
        durability = Policy.Durability.TransientLocal if topic == "/dreamtonav/plan" else Policy.Durability.Volatile
        qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), durability, Policy.History.KeepLast(10))
        readers[topic] = DataReader(dp, Topic(dp, "rt/" + name.lstrip("/"), cls, qos=qos), qos=qos)
    print("READY", flush=True)
    counts, last = {}, {}
    end = time.time() + seconds
    while time.time() < end:
        for topic, r in readers.items():
            for m in r.take(N=64):
                counts[topic] = counts.get(topic, 0) + 1
                last[topic] = summary(topic, m)
        if a.only_plan and counts:
            time.sleep(1.0)  # stay matched while the writer sees the acknowledgement
            break
        time.sleep(0.01)
    print("SUMMARY " + json.dumps({"counts": counts, "last": last}), flush=True)


if __name__ == "__main__":
    main()
