#!/usr/bin/env python3
"""A real MAVLink client (pymavlink) flies the simulated PX4 the way a companion computer
flies PX4: heartbeat as ONBOARD_CONTROLLER, stream BODY_NED velocity setpoints, enter
OFFBOARD, arm, climb, fly 1 m/s forward for 2 s, land. With `failsafe` it stops the stream
in OFFBOARD instead and times how long PX4 takes to leave OFFBOARD.

Usage: px4_offboard.py PORT|ADDRESS fly|failsafe   -> prints one JSON object on stdout.
"""
import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

# A port (UDP on loopback) or a whole pymavlink address (tcp:127.0.0.1:PORT).
address = sys.argv[1] if ":" in sys.argv[1] else f"udpout:127.0.0.1:{sys.argv[1]}"
scenario = sys.argv[2]
m = mavutil.mavlink_connection(address, source_system=1, source_component=191, dialect="common")
mav = mavutil.mavlink
state = {"acks": [], "texts": []}
last_hb = [0.0]


def heartbeat(force=False):
    now = time.monotonic()
    if force or now - last_hb[0] >= 1.0:
        m.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        last_hb[0] = now


def pump():
    while True:
        msg = m.recv_match(blocking=False)
        if msg is None:
            return
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            state["hb"] = msg
            state["hb_time"] = time.monotonic()
        elif t == "COMMAND_ACK":
            state["acks"].append((msg.command, msg.result))
        elif t == "STATUSTEXT":
            state["texts"].append(msg.text)
        elif t in ("LOCAL_POSITION_NED", "ATTITUDE", "EXTENDED_SYS_STATE"):
            state[t] = msg


def setpoint(fwd, right, down, yaw_rate):
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, fwd, right, down, 0, 0, 0, 0, yaw_rate)


def stream(seconds, sp):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        heartbeat()
        if sp is not None:
            setpoint(*sp)
        pump()
        time.sleep(0.05)  # 20 Hz


def command(cmd, *params, timeout=2.0, sp=None):
    p = list(params) + [0.0] * (7 - len(params))
    before = len(state["acks"])
    m.mav.command_long_send(1, 1, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        stream(0.05, sp)
        for c, r in state["acks"][before:]:
            if c == cmd:
                return r
    return None


def main_mode():
    hb = state.get("hb")
    return None if hb is None else (hb.custom_mode >> 16) & 0xFF


def armed():
    hb = state.get("hb")
    return hb is not None and bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


out = {"scenario": scenario}
deadline = time.monotonic() + 10
while "hb" not in state and time.monotonic() < deadline:
    heartbeat(force=True)
    stream(0.2, None)
hb = state.get("hb")
if hb is None:
    print(json.dumps({"error": "no heartbeat from the vehicle"}))
    sys.exit(1)
out["autopilot"] = hb.autopilot
out["mavtype"] = hb.type

zero = (0.0, 0.0, 0.0, 0.0)
out["offboard_without_stream"] = command(mav.MAV_CMD_DO_SET_MODE, 1, 6)
# Arming is refused while the estimator warms up: retry like a careful companion does.
arm = None
end = time.monotonic() + 10
while time.monotonic() < end:
    arm = command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, sp=zero)
    if arm == mav.MAV_RESULT_ACCEPTED:
        break
    stream(0.5, zero)
out["arm"] = arm
stream(1.5, zero)
out["offboard"] = command(mav.MAV_CMD_DO_SET_MODE, 1, 6, sp=zero)
stream(3.0, (0.0, 0.0, -0.5, 0.0))
stream(1.5, zero)
out["altitude_m"] = -state["LOCAL_POSITION_NED"].z

if scenario == "fly":
    p0 = state["LOCAL_POSITION_NED"]
    yaw = state["ATTITUDE"].yaw
    stream(2.0, (1.0, 0.0, 0.0, 0.0))
    stream(2.0, zero)
    p1 = state["LOCAL_POSITION_NED"]
    dx, dy = p1.x - p0.x, p1.y - p0.y
    out["forward_m"] = dx * math.cos(yaw) + dy * math.sin(yaw)
    out["lateral_m"] = -dx * math.sin(yaw) + dy * math.cos(yaw)
    out["land"] = command(mav.MAV_CMD_NAV_LAND, sp=zero)
    end = time.monotonic() + 15
    while time.monotonic() < end and armed():
        stream(0.2, None)
    ext = state.get("EXTENDED_SYS_STATE")
    out["landed"] = ext is not None and ext.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    out["disarmed"] = not armed()
else:
    out["mode_before"] = main_mode()
    t_stop = time.monotonic()
    left = None
    while time.monotonic() - t_stop < 5:
        stream(0.02, None)
        if main_mode() != 6:
            left = time.monotonic() - t_stop
            break
    out["left_offboard_after_s"] = left
    hb = state["hb"]
    out["mode_after"] = [(hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF]
    out["failsafe_text"] = any("offboard signal lost" in t for t in state["texts"])

print(json.dumps(out))
