#!/usr/bin/env python3
"""A MAVSDK client (the `mavsdk` wheel from PyPI, its native core libcmavsdk) flies the
simulated PX4 the way MAVSDK's documentation flies PX4: Mavsdk as a companion computer,
add_any_connection, wait for the autopilot, arm, take off, one set_velocity_body, then
offboard.start() (no setpoint stream before it: MAVSDK starts its own 20 Hz stream when a
setpoint is set), fly forward, offboard.stop(), land, wait until disarmed.

Usage: mavsdk_offboard.py PORT   -> prints one JSON object on stdout (with the refusal's
name in "offboard_start" when offboard.start() is refused, after landing).
"""
import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, VelocityBodyYawspeed
from mavsdk.plugins.telemetry import Telemetry

port = int(sys.argv[1])
out = {}


def wait_for(what, predicate, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    raise SystemExit(json.dumps({**out, "error": f"timed out waiting for {what}"}))


def result_name(call):
    """Runs a blocking MAVSDK call; the result's name ('SUCCESS' or the error's)."""
    try:
        call()
        return "SUCCESS"
    except Exception as e:  # MAVSDK raises ActionError / OffboardError with the result
        result = getattr(e, "_result", None) or getattr(e, "result", None)
        return getattr(result, "name", None) or str(e)


mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
out["connection"] = mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}").name
wait_for("a system", lambda: mavsdk.system_count() > 0, 15)
system = mavsdk.get_systems()[0]
wait_for("the autopilot", system.has_autopilot, 15)
out["discovered"] = True
out["autopilot"] = system.autopilot_type().name
out["vehicle"] = system.vehicle_type().name

telemetry = Telemetry(system)
action = Action(system)
offboard = Offboard(system)


def local():
    return telemetry.position_velocity_ned().position


# The estimator warms up for 2 s after boot; MAVSDK users wait for health the same way.
wait_for("armable", lambda: telemetry.health().is_armable, 15)
out["arm"] = result_name(action.arm)
out["takeoff"] = result_name(action.takeoff)
wait_for("in air", telemetry.in_air, 10)
wait_for("takeoff altitude", lambda: -local().down_m > 2.0, 15)
start = local()
out["altitude_m"] = -start.down_m

offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
out["offboard_start"] = result_name(offboard.start)
if out["offboard_start"] != "SUCCESS":
    # Refused (a stricter autopilot): land where it is and say so.
    out["land"] = result_name(action.land)
    print(json.dumps(out), flush=True)
    raise SystemExit(0)
wait_for("OFFBOARD in the heartbeat", lambda: telemetry.flight_mode().name == "OFFBOARD", 3)
out["flight_mode"] = telemetry.flight_mode().name
offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
time.sleep(2.0)
offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
time.sleep(1.5)
end = local()
yaw = math.radians(telemetry.attitude_euler().yaw_deg)
dn, de = end.north_m - start.north_m, end.east_m - start.east_m
out["forward_m"] = dn * math.cos(yaw) + de * math.sin(yaw)
out["lateral_m"] = -dn * math.sin(yaw) + de * math.cos(yaw)
out["offboard_stop"] = result_name(offboard.stop)

out["land"] = result_name(action.land)
wait_for("landed", lambda: not telemetry.in_air(), 20)
out["landed"] = True
wait_for("disarmed", lambda: not telemetry.armed(), 10)
out["disarmed"] = True
out["autopilot_at_end"] = system.autopilot_type().name
print(json.dumps(out), flush=True)
mavsdk.destroy()
