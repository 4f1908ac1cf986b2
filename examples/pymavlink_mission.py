"""Sail the paper's four-point mission with pymavlink.

Start the simulation first (it sends to UDP 14550, where this script listens):

    cargo run --release -- sim --speedup 20

then run `python examples/pymavlink_mission.py`. It waits for the boat, uploads the mission
from scenarios/four_point.waypoints, arms, switches to AUTO and prints each waypoint as it is
reached. Pass another connection string as the first argument, e.g. udpin:0.0.0.0:14551.
"""
import sys
import time

from pymavlink import mavutil, mavwp

url = sys.argv[1] if len(sys.argv) > 1 else "udpin:0.0.0.0:14550"
mission_file = sys.argv[2] if len(sys.argv) > 2 else "scenarios/four_point.waypoints"

conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
# The flight controller's HEARTBEAT: the companion's (component 191, an onboard controller,
# not an autopilot) comes through it too and may come first.
deadline = time.monotonic() + 30
while True:
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=max(0.1, deadline - time.monotonic()))
    if hb is None or time.monotonic() > deadline:
        sys.exit("no HEARTBEAT from a flight controller in 30 s")
    if hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
        break
conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
print(f"boat: system {conn.target_system}, mode {conn.flightmode}")

# Upload: MISSION_COUNT, then answer each MISSION_REQUEST(_INT) with MISSION_ITEM_INT.
wp = mavwp.MAVWPLoader()
wp.load(mission_file)
conn.mav.mission_count_send(conn.target_system, conn.target_component, wp.count())
while True:
    msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=10)
    if msg is None:
        sys.exit("no answer to the mission upload")
    if msg.get_type() == "MISSION_ACK":
        print("mission upload:", mavutil.mavlink.enums["MAV_MISSION_RESULT"][msg.type].name)
        break
    item = wp.wp(msg.seq)
    conn.mav.mission_item_int_send(
        conn.target_system, conn.target_component, item.seq, item.frame, item.command,
        item.current, item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        round(item.x * 1e7), round(item.y * 1e7), item.z)

conn.arducopter_arm()
conn.set_mode("AUTO")
deadline = time.time() + 600
while time.time() < deadline:
    msg = conn.recv_match(type=["MISSION_ITEM_REACHED", "MISSION_CURRENT", "STATUSTEXT"], blocking=True, timeout=5)
    if msg is None:
        continue
    if msg.get_type() == "MISSION_ITEM_REACHED":
        print(f"reached waypoint {msg.seq}")
    elif msg.get_type() == "STATUSTEXT":
        print("boat says:", msg.text)
    elif msg.mission_state == mavutil.mavlink.MISSION_STATE_COMPLETE:
        print("mission complete")
        break
