"""The mission protocol as a pymavlink script drives it: upload of `scenarios/four_point.waypoints`
(QGC WPL 110, read with `mavwp.MAVWPLoader`), download and item-by-item comparison, clear,
refusal of an unsupported command or frame with the specific MAV_MISSION_RESULT while the
previous mission stays, and an upload that survives lost items (the vehicle re-requests after
1500 ms for item 0, 250 ms for later ones, 5 times) and an out-of-order item (ignored, the
expected one asked for again at once).

Then what ArduPilot Rover does and ground stations rely on: a plan with DO_CHANGE_SPEED,
LOITER_TIME, NAV_DELAY and DO_JUMP is accepted and sailed (the jump repeated as often as it
says, the holds as long as they say, on the vehicle's clock); fence and rally plans are empty
(MISSION_COUNT 0, an empty upload or a clear ACCEPTED, a plan with points UNSUPPORTED); the
deprecated MISSION_REQUEST gets the float MISSION_ITEM; a "go to here" item (current = 2) is
obeyed in GUIDED only."""

import math
import time

from pymavlink import mavutil

from conftest import (
    HOME_LAT,
    HOME_LON,
    WAYPOINTS,
    command,
    distance_m,
    download,
    expect,
    recv,
    upload,
    wp_items,
)

M = mavutil.mavlink


def assert_same_mission(got, want):
    assert [m.seq for m in got] == list(range(len(want)))
    for m, w in zip(got, want):
        assert (m.x, m.y) == (w["x"], w["y"]), f"item {m.seq} position"
        assert (m.command, m.frame, m.param2) == (w["command"], w["frame"], w["param2"]), (
            f"item {m.seq} command/frame/param2"
        )
        assert m.autocontinue == w["autocontinue"]
        assert m.mission_type == M.MAV_MISSION_TYPE_MISSION


def test_the_waypoints_file_matches_the_scenario():
    items = wp_items(WAYPOINTS)
    assert len(items) == 5
    assert items[0]["frame"] == M.MAV_FRAME_GLOBAL
    assert all(i["command"] == M.MAV_CMD_NAV_WAYPOINT for i in items)
    assert all(i["param2"] == 10 for i in items[1:]), "acceptance radius 10 m"
    # North/east offsets from home as the companion computes them (WGS-84 equatorial radius,
    # flat earth): (0,0) (100,100) (200,0) (100,-100) (0,0).
    r = 6378137.0
    for it, (n, e) in zip(items, [(0, 0), (100, 100), (200, 0), (100, -100), (0, 0)]):
        north = math.radians(it["x"] / 1e7 - HOME_LAT) * r
        east = math.radians(it["y"] / 1e7 - HOME_LON) * r * math.cos(math.radians(HOME_LAT))
        assert abs(north - n) < 0.05 and abs(east - e) < 0.05, (it["seq"], north, east)


def test_clear_upload_download_and_refusals_keep_the_old_mission(sim):
    _, conn = sim
    items = wp_items(WAYPOINTS)

    # Clear: ACK, then a download finds nothing.
    conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    ack = expect(conn, "MISSION_ACK", 5)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    conn.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert expect(conn, "MISSION_COUNT", 5).count == 0
    current = expect(conn, "MISSION_CURRENT", 5)
    assert current.mission_state == M.MISSION_STATE_NO_MISSION

    # Upload the file, download it back.
    result, requested = upload(conn, items)
    assert result == M.MAV_MISSION_ACCEPTED
    assert requested == [0, 1, 2, 3, 4]
    assert_same_mission(download(conn), items)
    current = expect(conn, "MISSION_CURRENT", 5)
    assert current.total == 4 and current.mission_state == M.MISSION_STATE_NOT_STARTED

    # A mission with a local-frame take-off in it (a command ArduPilot does not store either):
    # UNSUPPORTED, and the old mission is still there.
    bad = [dict(it) for it in items]
    bad[2]["command"] = M.MAV_CMD_NAV_TAKEOFF_LOCAL
    result, requested = upload(conn, bad)
    assert result == M.MAV_MISSION_UNSUPPORTED
    assert requested == [0, 1, 2], "refused at the bad item"
    assert_same_mission(download(conn), items)

    # A body-frame waypoint: UNSUPPORTED_FRAME, old mission kept.
    bad = [dict(it) for it in items]
    bad[3]["frame"] = M.MAV_FRAME_BODY_NED
    result, requested = upload(conn, bad)
    assert result == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert requested == [0, 1, 2, 3]
    assert_same_mission(download(conn), items)


def twelve_items():
    """A 12-item mission (home and 11 waypoints on a line north of it)."""
    base = wp_items(WAYPOINTS)
    out = []
    for seq in range(12):
        it = dict(base[1 if seq else 0])
        it.update(seq=seq, x=base[0]["x"] + seq * 900, y=base[0]["y"] + (seq % 3) * 700)
        out.append(it)
    return out


def test_lost_items_are_requested_again_after_the_timeouts(sim):
    _, conn = sim
    items = twelve_items()
    stamps = []

    def every_fourth_lost(seq, nth):
        stamps.append((seq, time.monotonic()))
        return None if nth % 4 == 0 else items[seq]

    result, requested = upload(conn, items, every_fourth_lost)
    assert result == M.MAV_MISSION_ACCEPTED
    # Each dropped request is followed by a request for the same seq.
    repeats = [(i, s) for i, s in enumerate(requested) if i % 4 == 0]
    for i, s in repeats:
        assert requested[i + 1] == s, f"request {i} for {s} not repeated: {requested}"
        gap = stamps[i + 1][1] - stamps[i][1]
        want = 1.5 if s == 0 else 0.25
        # The vehicle's timer runs from its request; our clock adds loopback and parse time.
        assert want - 0.05 <= gap <= want + 0.35, f"re-request of {s} after {gap:.3f} s"
    assert sorted(set(requested)) == list(range(12))
    assert len(requested) == 12 + len(repeats)
    print(f"requests {requested}; re-request gaps " + ", ".join(
        f"#{s}: {stamps[i + 1][1] - stamps[i][1]:.3f} s" for i, s in repeats))
    assert_same_mission(download(conn), items)


def test_an_item_never_sent_cancels_the_upload_after_five_retries(sim):
    _, conn = sim
    items = twelve_items()
    result, requested = upload(conn, items, lambda seq, nth: None if seq == 2 else items[seq])
    assert result == M.MAV_MISSION_OPERATION_CANCELLED
    assert requested == [0, 1] + [2] * 6, "one request and 5 retries"
    # The scenario's mission (the four points) is still the vehicle's.
    assert_same_mission(download(conn), wp_items(WAYPOINTS))


def test_an_item_out_of_order_is_ignored_and_the_expected_one_asked_again(sim):
    _, conn = sim
    items = twelve_items()
    stamps = []
    sent_wrong = []

    def wrong_once(seq, nth):
        stamps.append(time.monotonic())
        if seq == 5 and not sent_wrong:
            sent_wrong.append(nth)
            return items[6]
        return items[seq]

    result, requested = upload(conn, items, wrong_once)
    assert result == M.MAV_MISSION_ACCEPTED
    i = sent_wrong[0]
    assert requested[i : i + 3] == [5, 5, 6], requested
    # Asked again at once on the wrong item, not after the 250 ms timeout.
    assert stamps[i + 1] - stamps[i] < 0.2, f"re-request after {stamps[i + 1] - stamps[i]:.3f} s"
    assert requested == list(range(6)) + [5] + list(range(6, 12))
    assert_same_mission(download(conn), items)


# ------------------------------------------------------------------------------------------
# What ArduPilot Rover accepts and ground stations write
# ------------------------------------------------------------------------------------------

# North/east offsets from home in degE7 at this latitude (WGS-84 equatorial radius, as the
# companion's flat earth).
DEG_E7_PER_M_NORTH = 1e7 / math.radians(1) / 6378137.0
DEG_E7_PER_M_EAST = DEG_E7_PER_M_NORTH / math.cos(math.radians(HOME_LAT))


def located(seq, command, north, east, param1=0.0):
    return dict(
        seq=seq, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=command, current=0,
        autocontinue=1, param1=param1, param2=0.0, param3=0.0, param4=0.0,
        x=int(round(HOME_LAT * 1e7 + north * DEG_E7_PER_M_NORTH)),
        y=int(round(HOME_LON * 1e7 + east * DEG_E7_PER_M_EAST)), z=0.0,
    )


def unlocated(seq, command, param1=0.0, param2=0.0):
    """A do-command, delay or jump as QGC writes it: frame MISSION, no position."""
    return dict(
        seq=seq, frame=M.MAV_FRAME_MISSION, command=command, current=0, autocontinue=1,
        param1=param1, param2=param2, param3=0.0, param4=0.0, x=0, y=0, z=0.0,
    )


def jump_plan():
    """Wind from the west (the scenario's): north-south legs are beam reaches. Sail north 80 m,
    set a speed, back south to hold station 15 s, wait 10 s, do it all once more (DO_JUMP to 1,
    repeat 1), then 40 m north."""
    return [
        located(0, M.MAV_CMD_NAV_WAYPOINT, 0, 0),
        located(1, M.MAV_CMD_NAV_WAYPOINT, 80, 0),
        unlocated(2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5),
        located(3, M.MAV_CMD_NAV_LOITER_TIME, 0, 5, param1=15),
        unlocated(4, M.MAV_CMD_NAV_DELAY, 10, -1),
        unlocated(5, M.MAV_CMD_DO_JUMP, 1, 1),
        located(6, M.MAV_CMD_NAV_WAYPOINT, 40, 0),
    ]


def test_a_plan_with_do_commands_holds_and_a_jump_is_accepted_and_sailed(start_sim):
    sim = start_sim(speedup=25)
    conn = sim.connect()
    plan = jump_plan()
    result, requested = upload(conn, plan)
    assert result == M.MAV_MISSION_ACCEPTED, result
    assert requested == list(range(len(plan)))
    got = download(conn)
    for m, w in zip(got, plan):
        assert (m.command, m.frame, m.param1, m.param2, m.x, m.y) == (
            w["command"], w["frame"], w["param1"], w["param2"], w["x"], w["y"]), m.seq
    # ATTITUDE at 10 Hz of vehicle time: the clock below then reads to 0.1 s.
    interval = command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    assert interval == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    conn.set_mode("AUTO")
    expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_DO_SET_MODE)

    # The vehicle's clock: the companion sends a period's events before that period's streams,
    # so an event is stamped with the time_boot_ms of the next ATTITUDE (due every period).
    stamps, pending = [], []
    reached, currents, holds = [], [], []
    deadline = time.monotonic() + 120
    complete = False
    while not (complete and not pending):
        assert time.monotonic() < deadline, f"not complete; reached {reached}, current {currents}"
        m = recv(conn, None, 5)
        assert m is not None, "the sim went silent"
        t = m.get_type()
        if t == "ATTITUDE":
            stamps.append(m.time_boot_ms)
            for kind, value in pending:
                kind.append((value, m.time_boot_ms))
            pending = []
        elif t == "MISSION_ITEM_REACHED":
            pending.append((reached, m.seq))
        elif t == "MISSION_CURRENT":
            if not currents or currents[-1][0] != m.seq:
                currents.append((m.seq, None))
            complete = complete or m.mission_state == M.MISSION_STATE_COMPLETE
        elif t == "STATUSTEXT" and m.text.startswith("Holding station"):
            pending.append((holds, m.text))
    seqs = [s for s, _ in reached]
    assert seqs == [1, 3, 4, 1, 3, 4, 6], reached
    # The do-command and the jump are never the current item.
    assert not {2, 5} & {s for s, _ in currents}, currents
    assert [h for h, _ in holds] == ["Holding station at #3 for 15 s",
                                     "Holding station at #4 for 10 s"] * 2, holds
    # Each hold lasts its time on the vehicle's clock, from its start to its item's
    # MISSION_ITEM_REACHED: it starts at the first control period after the arrival and ends
    # at the first one after its time, so it lasts up to two control periods more (MPC_T,
    # 0.5 s by default, or longer when the vehicle's clock steps further), and the stamps are
    # as fine as the clock's step plus ATTITUDE's 0.1 s. The step is measured: at 25x on a
    # loaded machine the clock advances 0.1 s to seconds at a time.
    done = [(s, ms) for s, ms in reached if s in (3, 4)]
    print("holds (vehicle s): " + ", ".join(
        f"#{seq} {(end - begin) / 1000:.1f}" for (_, begin), (seq, end) in zip(holds, done)))
    for (text, begin), (seq, end) in zip(holds, done):
        want = 15.0 if seq == 3 else 10.0
        held = (end - begin) / 1000
        during = [b - a for a, b in zip(stamps, stamps[1:]) if begin <= a < end]
        step = max(during) / 1000
        period = max(0.5, step)
        assert want - step - 0.1 <= held <= want + 2 * period + step + 0.1, (
            f"{text}: held {held:.2f} s, clock steps up to {step:.2f} s")
    print("reached (seq, vehicle s): " + ", ".join(f"{s} {ms / 1000:.1f}" for s, ms in reached))


def send_typed(conn, msg, mission_type, count=None):
    if msg == "list":
        conn.mav.mission_request_list_send(1, 1, mission_type)
    elif msg == "count":
        conn.mav.mission_count_send(1, 1, count, mission_type)
    elif msg == "clear":
        conn.mav.mission_clear_all_send(1, 1, mission_type)


def test_fence_and_rally_are_empty_and_only_an_empty_upload_is_accepted(sim):
    _, conn = sim
    for kind in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        send_typed(conn, "list", kind)
        c = expect(conn, "MISSION_COUNT", 2, lambda m: m.mission_type == kind)
        assert c.count == 0
        send_typed(conn, "count", kind, 0)
        a = expect(conn, "MISSION_ACK", 2, lambda m: m.mission_type == kind)
        assert a.type == M.MAV_MISSION_ACCEPTED
        send_typed(conn, "count", kind, 4)
        a = expect(conn, "MISSION_ACK", 2, lambda m: m.mission_type == kind)
        assert a.type == M.MAV_MISSION_UNSUPPORTED, "a fence that is not enforced is refused"
        send_typed(conn, "clear", kind)
        a = expect(conn, "MISSION_ACK", 2, lambda m: m.mission_type == kind)
        assert a.type == M.MAV_MISSION_ACCEPTED
    # The flight plan is untouched.
    assert len(download(conn)) == 5


def test_the_deprecated_mission_request_gets_a_float_mission_item(sim):
    _, conn = sim
    want = wp_items(WAYPOINTS)[2]
    conn.mav.mission_request_send(1, 1, 2, M.MAV_MISSION_TYPE_MISSION)
    item = expect(conn, "MISSION_ITEM", 2, lambda m: m.seq == 2)
    assert item.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM
    assert abs(item.x - want["x"] / 1e7) < 1e-5 and abs(item.y - want["y"] / 1e7) < 1e-5
    assert (item.command, item.param2) == (want["command"], want["param2"])
    hint = expect(conn, "STATUSTEXT", 2, lambda m: "MISSION_REQUEST_INT" in m.text)
    assert hint.severity == M.MAV_SEVERITY_WARNING


def go_to_here(conn, north, east, deprecated=False):
    it = located(0, M.MAV_CMD_NAV_WAYPOINT, north, east)
    if deprecated:
        conn.mav.mission_item_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, it["command"], 2, 1,
                                   0, 0, 0, 0, it["x"] / 1e7, it["y"] / 1e7, 0,
                                   M.MAV_MISSION_TYPE_MISSION)
    else:
        conn.mav.mission_item_int_send(1, 1, 0, it["frame"], it["command"], 2, 1, 0, 0, 0, 0,
                                       it["x"], it["y"], 0, M.MAV_MISSION_TYPE_MISSION)
    return expect(conn, "MISSION_ACK", 2).type


def test_go_to_here_is_obeyed_in_guided_only(start_sim):
    sim = start_sim(speedup=50)
    conn = sim.connect()
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    # Not in GUIDED: ArduPilot Rover answers MAV_MISSION_ERROR.
    assert go_to_here(conn, 60, 0) == M.MAV_MISSION_ERROR
    conn.set_mode("GUIDED")
    expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcSystem() == 1 and h.custom_mode == 15)
    # Mission Planner's older float form, then QGC's INT form to another point.
    assert go_to_here(conn, -40, 0, deprecated=True) == M.MAV_MISSION_ACCEPTED
    assert go_to_here(conn, 60, 0) == M.MAV_MISSION_ACCEPTED
    target = (HOME_LAT + 60 * DEG_E7_PER_M_NORTH / 1e7, HOME_LON)
    arrived = expect(conn, "STATUSTEXT", 60, lambda m: m.text == "Arrived")
    assert arrived is not None
    pos = expect(conn, "GLOBAL_POSITION_INT", 5)
    away = distance_m(target[0], target[1], pos.lat / 1e7, pos.lon / 1e7)
    assert away < 15, f"arrived {away:.1f} m from the go-to point"
    # Not a mission: the plan is still the scenario's four points.
    assert len(download(conn)) == 5
