"""Numbers the MAVLink dialect has no name for still get their specific answer: a command
id outside the dialect gets COMMAND_ACK UNSUPPORTED (as COMMAND_LONG and COMMAND_INT), and a
mission item with an unknown command or frame ends the upload with MAV_MISSION_UNSUPPORTED or
MAV_MISSION_UNSUPPORTED_FRAME at once, the old mission kept."""

from conftest import WAYPOINTS, download, recv, upload, wp_items
from pymavlink import mavutil


def test_unknown_command_ids_are_acked_unsupported(sim):
    _, conn = sim
    for cmd in (12345, 65000):
        conn.mav.command_long_send(1, 1, cmd, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = recv(conn, "COMMAND_ACK", 5.0, lambda a, c=cmd: a.command == c)
        assert ack is not None, f"no ACK for command {cmd}"
        assert ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
        assert (ack.target_system, ack.target_component) == (255, 190)
    conn.mav.command_int_send(1, 1, 0, 23456, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = recv(conn, "COMMAND_ACK", 5.0, lambda a: a.command == 23456)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED


def test_mission_items_with_unknown_numbers_are_refused_specifically(sim):
    _, conn = sim
    items = wp_items(WAYPOINTS)
    before = [(m.seq, m.x, m.y) for m in download(conn)]
    for field, value, expected in (
        ("command", 12345, mavutil.mavlink.MAV_MISSION_UNSUPPORTED),
        ("frame", 77, mavutil.mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    ):
        bad = [dict(it) for it in items]
        bad[2][field] = value
        result, requested = upload(conn, bad, timeout=10.0)
        assert result == expected, (field, result, requested)
        assert requested == [0, 1, 2], "refused at the bad item, not after re-requests"
        assert [(m.seq, m.x, m.y) for m in download(conn)] == before, "the old mission stays"
