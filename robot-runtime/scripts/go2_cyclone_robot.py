#!/usr/bin/env python3
"""A Unitree Go2 stand-in on Eclipse Cyclone DDS (PyPI `cyclonedds`), for the interop test.

The types are declared here the way unitree_sdk2(_python)'s IDL declares them (`@final`,
sequential ids, the SDK's SportModeState_ layout with `path_point` and `uint8 temperature`),
under the SDK's type names, with Cyclone's default QoS as the SDK uses it. Cyclone serializes
and deserializes them itself, so a difference in type name, layout or QoS between these and the
driver's RustDDS endpoints shows up as no match or as wrong values.

Behaviour (the protocol facts only): CheckMode answers the running service; StandUp -> mode 6
(joint lock, Move ignored), body height 0.32; BalanceStand -> mode 1; Move (noreply) -> mode 3,
walks for at most 1 s after the last Move; StopMove -> mode 1. State at 100 Hz on
rt/sportmodestate with `position` integrated from the Moves, starting at a non-zero pose.

Usage: go2_cyclone_robot.py DOMAIN SECONDS [ros-layout] (ends early when stdin closes;
`ros-layout` publishes the state in the ROS 2 .msg layout of the same type name, the trap). Prints `READY` when its endpoints exist, one line per
request (`REQ <api_id> <noreply> <parameter>`), and `SUMMARY <json>` at the end.
Run with CYCLONEDDS_URI restricting Cyclone to the loopback interface.
"""

import json
import math
import select
import sys
import time
from dataclasses import dataclass, field

import cyclonedds.idl as idl
import cyclonedds.idl.annotations as annotate
import cyclonedds.idl.types as types
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestIdentity_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestIdentity_"):
    id: types.int64
    api_id: types.int64


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestLease_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestLease_"):
    id: types.int64


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestPolicy_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestPolicy_"):
    priority: types.int32
    noreply: bool


@dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestHeader_(idl.IdlStruct, typename="unitree_api.msg.dds_.RequestHeader_"):
    identity: RequestIdentity_
    lease: RequestLease_
    policy: RequestPolicy_


@dataclass
@annotate.final
@annotate.autoid("sequential")
class Request_(idl.IdlStruct, typename="unitree_api.msg.dds_.Request_"):
    header: RequestHeader_
    parameter: str
    binary: types.sequence[types.uint8]


@dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseStatus_(idl.IdlStruct, typename="unitree_api.msg.dds_.ResponseStatus_"):
    code: types.int32


@dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseHeader_(idl.IdlStruct, typename="unitree_api.msg.dds_.ResponseHeader_"):
    identity: RequestIdentity_
    status: ResponseStatus_


@dataclass
@annotate.final
@annotate.autoid("sequential")
class Response_(idl.IdlStruct, typename="unitree_api.msg.dds_.Response_"):
    header: ResponseHeader_
    data: str
    binary: types.sequence[types.uint8]


@dataclass
@annotate.final
@annotate.autoid("sequential")
class TimeSpec_(idl.IdlStruct, typename="unitree_go.msg.dds_.TimeSpec_"):
    sec: types.int32
    nanosec: types.uint32


@dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUState_(idl.IdlStruct, typename="unitree_go.msg.dds_.IMUState_"):
    quaternion: types.array[types.float32, 4]
    gyroscope: types.array[types.float32, 3]
    accelerometer: types.array[types.float32, 3]
    rpy: types.array[types.float32, 3]
    temperature: types.uint8


@dataclass
@annotate.final
@annotate.autoid("sequential")
class PathPoint_(idl.IdlStruct, typename="unitree_go.msg.dds_.PathPoint_"):
    t_from_start: types.float32
    x: types.float32
    y: types.float32
    yaw: types.float32
    vx: types.float32
    vy: types.float32
    vyaw: types.float32


@dataclass
@annotate.final
@annotate.autoid("sequential")
class SportModeState_(idl.IdlStruct, typename="unitree_go.msg.dds_.SportModeState_"):
    stamp: TimeSpec_
    error_code: types.uint32
    imu_state: IMUState_
    mode: types.uint8
    progress: types.float32
    gait_type: types.uint8
    foot_raise_height: types.float32
    position: types.array[types.float32, 3]
    body_height: types.float32
    velocity: types.array[types.float32, 3]
    yaw_speed: types.float32
    range_obstacle: types.array[types.float32, 4]
    foot_force: types.array[types.int16, 4]
    foot_position_body: types.array[types.float32, 12]
    foot_speed_body: types.array[types.float32, 12]
    path_point: types.array[PathPoint_, 10]


@dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUStateRos_(idl.IdlStruct, typename="unitree_go.msg.dds_.IMUState_"):
    quaternion: types.array[types.float32, 4]
    gyroscope: types.array[types.float32, 3]
    accelerometer: types.array[types.float32, 3]
    rpy: types.array[types.float32, 3]
    temperature: types.int8


@dataclass
@annotate.final
@annotate.autoid("sequential")
class SportModeStateRos_(idl.IdlStruct, typename="unitree_go.msg.dds_.SportModeState_"):
    """The trap: unitree_ros2's .msg of the same name (no path_point, int8 temperature)."""

    stamp: TimeSpec_
    error_code: types.uint32
    imu_state: IMUStateRos_
    mode: types.uint8
    progress: types.float32
    gait_type: types.uint8
    foot_raise_height: types.float32
    position: types.array[types.float32, 3]
    body_height: types.float32
    velocity: types.array[types.float32, 3]
    yaw_speed: types.float32
    range_obstacle: types.array[types.float32, 4]
    foot_force: types.array[types.int16, 4]
    foot_position_body: types.array[types.float32, 12]
    foot_speed_body: types.array[types.float32, 12]


def main():
    domain, seconds = int(sys.argv[1]), float(sys.argv[2])
    ros_layout = len(sys.argv) > 3 and sys.argv[3] == "ros-layout"
    dp = DomainParticipant(domain)
    t_req = Topic(dp, "rt/api/sport/request", Request_)
    t_resp = Topic(dp, "rt/api/sport/response", Response_)
    t_sw_req = Topic(dp, "rt/api/motion_switcher/request", Request_)
    t_sw_resp = Topic(dp, "rt/api/motion_switcher/response", Response_)
    t_state = Topic(dp, "rt/sportmodestate", SportModeStateRos_ if ros_layout else SportModeState_)
    # Cyclone's default QoS, as the SDK's ChannelFactory uses it.
    req_r, sw_req_r = DataReader(dp, t_req), DataReader(dp, t_sw_req)
    resp_w, sw_resp_w = DataWriter(dp, t_resp), DataWriter(dp, t_sw_resp)
    state_w = DataWriter(dp, t_state)
    print("READY", flush=True)

    mode, height = 0, 0.08
    x, y, yaw = 1.0, -0.5, 0.3  # the robot's odometry does not start at zero
    vel, last_move = (0.0, 0.0, 0.0), None
    summary = {"check_mode": 0, "stand_up": 0, "balance_stand": 0, "moves": 0, "moves_ignored": 0, "stop_moves": 0, "max_vx": 0.0, "decode_errors": 0}
    t0 = time.monotonic()
    last = t0
    next_state = t0

    def answer(w, req, code, data=""):
        if not req.header.policy.noreply:
            w.write(Response_(header=ResponseHeader_(identity=req.header.identity, status=ResponseStatus_(code=code)), data=data, binary=[]))

    while time.monotonic() - t0 < seconds:
        if select.select([sys.stdin], [], [], 0)[0] and not sys.stdin.read(1):
            break  # stdin closed: the test is done
        for req in sw_req_r.take(N=16):
            if not isinstance(req, Request_):
                continue  # an instance-state change (a writer went away), not data
            print("REQ", req.header.identity.api_id, int(req.header.policy.noreply), req.parameter, flush=True)
            if req.header.identity.api_id == 1001:
                summary["check_mode"] += 1
                answer(sw_resp_w, req, 0, json.dumps({"form": "0", "name": "mcf"}))
            else:
                answer(sw_resp_w, req, 3203)
        now = time.monotonic()
        for req in req_r.take(N=64):
            if not isinstance(req, Request_):
                continue
            api = req.header.identity.api_id
            if api != 1008:
                print("REQ", api, int(req.header.policy.noreply), req.parameter, flush=True)
            if api == 1004:
                summary["stand_up"] += 1
                mode, height = 6, 0.32
                answer(resp_w, req, 0)
            elif api == 1002:
                summary["balance_stand"] += 1
                mode = 1
                answer(resp_w, req, 0)
            elif api == 1008:
                try:
                    p = json.loads(req.parameter)
                    v = (float(p["x"]), float(p["y"]), float(p["z"]))
                except (ValueError, KeyError, TypeError):
                    summary["decode_errors"] += 1
                    continue
                if mode in (1, 3):
                    summary["moves"] += 1
                    summary["max_vx"] = max(summary["max_vx"], v[0])
                    vel, last_move, mode = v, now, 3
                else:
                    summary["moves_ignored"] += 1
                answer(resp_w, req, 0)
            elif api == 1003:
                summary["stop_moves"] += 1
                vel, last_move = (0.0, 0.0, 0.0), None
                if mode == 3:
                    mode = 1
                answer(resp_w, req, 0)
            else:
                answer(resp_w, req, 3203)
        if last_move is not None and now - last_move > 1.0:
            vel, last_move, mode = (0.0, 0.0, 0.0), None, 1
        dt, last = now - last, now
        yaw += vel[2] * dt
        x += (vel[0] * math.cos(yaw) - vel[1] * math.sin(yaw)) * dt
        y += (vel[0] * math.sin(yaw) + vel[1] * math.cos(yaw)) * dt
        if now >= next_state:
            next_state += 0.01
            c, s = math.cos(yaw), math.sin(yaw)
            fields = dict(
                stamp=TimeSpec_(sec=int(now), nanosec=0),
                error_code=0,
                imu_state=IMUState_(quaternion=[1.0, 0.0, 0.0, 0.0], gyroscope=[0.0, 0.0, vel[2]], accelerometer=[0.0, 0.0, 9.81], rpy=[0.0, 0.0, yaw], temperature=35),
                mode=mode,
                progress=0.0,
                gait_type=1 if mode == 3 else 0,
                foot_raise_height=0.08,
                position=[x, y, height],
                body_height=height,
                velocity=[c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], 0.0],
                yaw_speed=vel[2],
                range_obstacle=[5.0] * 4,
                foot_force=[150, 151, 152, 153],
                foot_position_body=[0.0] * 12,
                foot_speed_body=[0.0] * 12,
            )
            if ros_layout:
                fields["imu_state"] = IMUStateRos_(**{k: getattr(fields["imu_state"], k) for k in ("quaternion", "gyroscope", "accelerometer", "rpy", "temperature")})
                state_w.write(SportModeStateRos_(**fields))
            else:
                state_w.write(SportModeState_(**fields, path_point=[PathPoint_(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)] * 10))
        time.sleep(0.002)
    summary["final_mode"] = mode
    print("SUMMARY", json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
