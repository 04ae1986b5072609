#!/usr/bin/env python3
"""PX4's parameter protocol, read and written by real MAVLink clients against `sim px4`:

- pymavlink, message by message: PARAM_REQUEST_READ by name (a float, COM_OF_LOSS_T, and an
  integer, MAV_0_CONFIG, which PX4 encodes byte-wise in the float field), PARAM_SET and the
  PARAM_VALUE that confirms it, PARAM_REQUEST_LIST and its count, a name PX4 does not have
  (no answer, as PX4).
- MAVSDK's Param plugin (the `mavsdk` wheel), which reads PX4's encoding itself.

Usage: px4_params.py pymavlink|mavsdk ADDRESS   -> prints one JSON object on stdout.
ADDRESS is what the client connects to: udpout:127.0.0.1:PORT, tcp:127.0.0.1:PORT.
"""
import json
import os
import struct
import sys
import time

client, address = sys.argv[1], sys.argv[2]
out = {}


def pymavlink_client():
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(address, source_system=1, source_component=191, dialect="common")
    mav = mavutil.mavlink
    m.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    out["heartbeat"] = hb is not None
    target = (hb.get_srcSystem(), hb.get_srcComponent()) if hb else (1, 1)

    def read(name, timeout=3.0):
        m.mav.param_request_read_send(target[0], target[1], name.encode(), -1)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if msg is not None and msg.param_id == name:
                return msg
        return None

    def value(msg):
        if msg.param_type == mav.MAV_PARAM_TYPE_INT32:
            return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
        return msg.param_value

    loss = read("COM_OF_LOSS_T")
    out["COM_OF_LOSS_T"] = value(loss) if loss else None
    out["COM_OF_LOSS_T_type"] = loss.param_type if loss else None
    mav0 = read("MAV_0_CONFIG")
    out["MAV_0_CONFIG"] = value(mav0) if mav0 else None
    out["MAV_0_CONFIG_type"] = mav0.param_type if mav0 else None
    out["count"] = loss.param_count if loss else None
    out["unknown_answered"] = read("NOT_A_PX4_PARAM", timeout=1.0) is not None

    m.mav.param_set_send(target[0], target[1], b"COM_OF_LOSS_T", 0.5, mav.MAV_PARAM_TYPE_REAL32)
    ack = None
    end = time.monotonic() + 3
    while time.monotonic() < end and ack is None:
        msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None and msg.param_id == "COM_OF_LOSS_T":
            ack = msg
    out["set_confirmed"] = value(ack) if ack else None
    again = read("COM_OF_LOSS_T")
    out["read_back"] = value(again) if again else None

    m.mav.param_request_list_send(target[0], target[1])
    names = set()
    end = time.monotonic() + 3
    while time.monotonic() < end and (out["count"] is None or len(names) < out["count"]):
        msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None:
            names.add(msg.param_id)
    out["listed"] = len(names)


def mavsdk_client():
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param import Param

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    url = address.replace("udpout:", "udpout://").replace("tcp:", "tcpout://")
    out["connection"] = mavsdk.add_any_connection(url).name
    end = time.monotonic() + 15
    while time.monotonic() < end and not (mavsdk.system_count() > 0 and mavsdk.get_systems()[0].has_autopilot()):
        time.sleep(0.05)
    system = mavsdk.get_systems()[0]
    param = Param(system)
    out["COM_OF_LOSS_T"] = param.get_param_float("COM_OF_LOSS_T")
    out["MAV_0_CONFIG"] = param.get_param_int("MAV_0_CONFIG")
    out["EKF2_OF_CTRL"] = param.get_param_int("EKF2_OF_CTRL")
    param.set_param_float("COM_OF_LOSS_T", 0.5)
    out["read_back"] = param.get_param_float("COM_OF_LOSS_T")


try:
    pymavlink_client() if client == "pymavlink" else mavsdk_client()
except Exception as e:  # the test prints what was read before the failure
    out["error"] = f"{type(e).__name__}: {e}"
print(json.dumps(out))
