"""Tacking over MAVLink: `sailmpc sim --scenario scenarios/upwind.toml` (true wind from the north at
5 m/s) at 20x real time, a mission uploaded from `scenarios/upwind.waypoints` with one waypoint
300 m dead upwind of home, armed and put in AUTO from pymavlink. The boat beats to it: the
companion announces its tacks by STATUSTEXT ("Tacking to port", "Tack complete in 6.0 s"),
every tack completes within SAIL_TACK_TMAX, it is never in irons, the cross-track error that
NAV_CONTROLLER_OUTPUT reports stays inside the SAIL_XTRACK_MAX corridor, and
MISSION_ITEM_REACHED 1 arrives."""

import re

from pymavlink import mavutil

from conftest import REPO, expect, recv, upload, wp_items

M = mavutil.mavlink
UPWIND = REPO / "scenarios" / "upwind.waypoints"


def param(conn, name):
    conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    return expect(conn, "PARAM_VALUE", 5, lambda p: p.param_id == name).param_value


def test_a_waypoint_dead_upwind_is_reached_by_tacking(start_sim):
    sim = start_sim(speedup=20, extra=["--scenario", str(REPO / "scenarios" / "upwind.toml")])
    conn = sim.connect()
    corridor = param(conn, "SAIL_XTRACK_MAX")
    tack_limit = param(conn, "SAIL_TACK_TMAX")
    assert param(conn, "SAIL_TACKING") == 1.0
    result, _ = upload(conn, wp_items(UPWIND))
    assert result == M.MAV_MISSION_ACCEPTED
    conn.arducopter_arm()
    expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    conn.set_mode("AUTO")
    expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 10)
    texts, xtrack, reached = [], [], []
    while not reached:
        m = recv(conn, ["STATUSTEXT", "NAV_CONTROLLER_OUTPUT", "MISSION_ITEM_REACHED"], 60)
        assert m is not None, f"no arrival within 60 s wall; status texts: {texts}"
        t = m.get_type()
        if t == "STATUSTEXT":
            texts.append(m.text)
        elif t == "NAV_CONTROLLER_OUTPUT":
            xtrack.append(abs(m.xtrack_error))
        else:
            reached.append(m.seq)
    print("\n".join(texts))
    assert reached == [1]
    tacks = [s for s in texts if s.startswith("Tacking to ")]
    assert len(tacks) >= 2, texts
    durations = [float(x) for s in texts for x in re.findall(r"Tack complete in ([0-9.]+) s", s)]
    assert durations and max(durations) < tack_limit, durations
    assert not any("irons" in s for s in texts), texts
    assert max(xtrack) <= corridor, f"cross-track up to {max(xtrack):.1f} m, corridor {corridor}"
    print(f"{len(tacks)} tacks, longest {max(durations):.1f} s, max |xtrack| {max(xtrack):.1f} m")
