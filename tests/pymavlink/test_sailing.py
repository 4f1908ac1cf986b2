"""Sailing the boat from pymavlink at 50x real time: upload the four-point mission from
`scenarios/four_point.waypoints`, `arducopter_arm`, `set_mode('AUTO')`, and the mission completes
(MISSION_ITEM_REACHED 1, 2, 3, 4 in order, MISSION_CURRENT reaching MISSION_STATE_COMPLETE,
cross-track error bounded); RTL brings the boat back within the acceptance radius of home;
HOLD eases the sail fully (SERVO4 = 2000 us = 90 deg) and centres the rudder."""

from pymavlink import mavutil

from conftest import HOME_LAT, HOME_LON, WAYPOINTS, distance_m, expect, recv, upload, wp_items

M = mavutil.mavlink
SPEEDUP = 50


def arm_and_auto(conn):
    result, _ = upload(conn, wp_items(WAYPOINTS))
    assert result == M.MAV_MISSION_ACCEPTED
    conn.arducopter_arm()
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    conn.set_mode("AUTO")
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 10)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_the_four_point_mission_completes_in_order(start_sim):
    sim = start_sim(speedup=SPEEDUP)
    conn = sim.connect()
    arm_and_auto(conn)
    reached, xtrack, states = [], [], []
    texts = []
    while True:
        m = recv(
            conn,
            ["MISSION_ITEM_REACHED", "NAV_CONTROLLER_OUTPUT", "MISSION_CURRENT", "STATUSTEXT"],
            60,
        )
        assert m is not None, f"mission did not complete in 60 s wall; reached {reached}"
        t = m.get_type()
        if t == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif t == "NAV_CONTROLLER_OUTPUT":
            xtrack.append(abs(m.xtrack_error))
        elif t == "STATUSTEXT":
            texts.append(m.text)
        elif t == "MISSION_CURRENT":
            states.append(m.mission_state)
            if m.mission_state == M.MISSION_STATE_COMPLETE:
                break
    assert reached == [1, 2, 3, 4]
    assert M.MISSION_STATE_ACTIVE in states
    assert "Mission complete" in texts and "Reached waypoint #4" in texts
    # Legs II and III lie 45 deg off the 3 m/s wind, inside the boat's beat angle (49 deg):
    # the sailing guidance beats them close-hauled inside the SAIL_XTRACK_MAX corridor
    # (25 m), so the cross-track error reaches about 21 m there.
    assert len(xtrack) > 50, "NAV_CONTROLLER_OUTPUT streams while sailing"
    assert max(xtrack) <= 25.0, f"cross-track error up to {max(xtrack):.1f} m"
    print(f"reached {reached}; max |xtrack| {max(xtrack):.2f} m over {len(xtrack)} reports")


def test_rtl_comes_home_and_hold_eases_the_sail(start_sim):
    sim = start_sim(speedup=SPEEDUP)
    conn = sim.connect()
    arm_and_auto(conn)
    sail_in_auto = []
    # Sail two legs; the boat is then about 200 m north of home, and home is a beam reach
    # away (wind from 270). (From waypoint 1 home lies 45 deg off the wind and the boat
    # beats home: test_rtl_from_waypoint_1_beats_home.)
    while True:
        m = recv(conn, ["MISSION_ITEM_REACHED", "SERVO_OUTPUT_RAW"], 30)
        assert m is not None, "waypoint 2 not reached"
        if m.get_type() == "SERVO_OUTPUT_RAW":
            sail_in_auto.append(m.servo4_raw)
        elif m.seq == 2:
            break
    pos = expect(conn, "GLOBAL_POSITION_INT", 5)
    away = distance_m(HOME_LAT, HOME_LON, pos.lat / 1e7, pos.lon / 1e7)
    assert away > 150, f"only {away:.0f} m from home"
    assert min(sail_in_auto) < 1900, "the sail was trimmed in while sailing"

    conn.set_mode_rtl()  # MAV_CMD_NAV_RETURN_TO_LAUNCH, as pymavlink sends it
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 11)
    expect(conn, "STATUSTEXT", 30, lambda t: t.text == "Arrived", "'Arrived' after RTL")
    # The next 3 s of simulated time (six position reports): arrival is declared inside the
    # 10 m acceptance radius (WP_RADIUS) or on passing home, so the boat must come within it,
    # give or take the 0.5 s between reports at 2-3 m/s (2 m of margin).
    after = []
    for _ in range(6):
        pos = expect(conn, "GLOBAL_POSITION_INT", 5)
        after.append(distance_m(HOME_LAT, HOME_LON, pos.lat / 1e7, pos.lon / 1e7))
    assert min(after) < 12.0, f"{min(after):.1f} m from home at best after 'Arrived'"
    print(f"RTL from {away:.0f} m; after arrival " + ", ".join(f"{d:.1f}" for d in after) + " m")

    # HOLD while armed: sail eased fully out (servo4 2000 us = 90 deg), rudder centred.
    conn.set_mode("HOLD")
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 4)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    # Skip one report (it may predate the switch), then every report says eased and centred.
    expect(conn, "SERVO_OUTPUT_RAW", 5)
    for _ in range(3):
        servo = expect(conn, "SERVO_OUTPUT_RAW", 5)
        assert servo.servo4_raw == 2000, f"sail {servo.servo4_raw} us in HOLD"
        assert servo.servo1_raw == 1500, f"rudder {servo.servo1_raw} us in HOLD"


def test_rtl_from_waypoint_1_beats_home(start_sim):
    """From waypoint I home lies 45 deg off the 3 m/s wind, inside the boat's beat angle:
    RTL has to beat there (before the sailing guidance, the boat stalled and never arrived)."""
    sim = start_sim(speedup=SPEEDUP)
    conn = sim.connect()
    arm_and_auto(conn)
    expect(conn, "MISSION_ITEM_REACHED", 30, lambda m: m.seq == 1, "waypoint 1")
    conn.set_mode_rtl()
    expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 11)
    texts = []
    while "Arrived" not in texts:
        m = recv(conn, "STATUSTEXT", 60)
        assert m is not None, f"RTL did not arrive in 60 s wall; status texts {texts}"
        texts.append(m.text)
    print(texts)
    assert any(t.startswith("Beating upwind") or t.startswith("Tacking") for t in texts), texts
    pos = expect(conn, "GLOBAL_POSITION_INT", 5)
    assert distance_m(HOME_LAT, HOME_LON, pos.lat / 1e7, pos.lon / 1e7) < 15.0
