"""The mission protocol as a pymavlink script drives it: upload of `sitl/four_point.waypoints`
(QGC WPL 110, read with `mavwp.MAVWPLoader`), download and item-by-item comparison, clear,
refusal of an unsupported command or frame with the specific MAV_MISSION_RESULT while the
previous mission stays, and an upload that survives lost items (the vehicle re-requests after
1500 ms for item 0, 250 ms for later ones, 5 times) and an out-of-order item (ignored, the
expected one asked for again at once)."""

import math
import time

from pymavlink import mavutil

from conftest import HOME_LAT, HOME_LON, WAYPOINTS, download, expect, upload, wp_items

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

    # A mission with a take-off in it: UNSUPPORTED, and the old mission is still there.
    bad = [dict(it) for it in items]
    bad[2]["command"] = M.MAV_CMD_NAV_TAKEOFF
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
