"""Commands and telemetry streams: every command the companion does not implement gets a
COMMAND_ACK with MAV_RESULT_UNSUPPORTED at once (COMMAND_LONG and COMMAND_INT), and
MAV_CMD_SET_MESSAGE_INTERVAL sets a stream's rate on the vehicle's (simulated) clock: ATTITUDE
asked for at 5 Hz arrives at 5 Hz of time_boot_ms, which at 20x real time is 100 a wall second;
-1 stops it and 0 restores the default 4 Hz."""

import time

from pymavlink import mavutil

from conftest import command, expect, recv

M = mavutil.mavlink

# Commands in the dialect that a sailing companion does not implement (QGC and MAVProxy send
# some of these on connect and wait for each answer).
UNIMPLEMENTED = [
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_DO_FLIGHTTERMINATION,
    M.MAV_CMD_PREFLIGHT_CALIBRATION,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_VIDEO_START_CAPTURE,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
]


def test_unimplemented_commands_are_acked_unsupported(sim):
    _, conn = sim
    for cmd in UNIMPLEMENTED:
        sent = time.monotonic()
        assert command(conn, cmd, 1, 2, 3, 4, 5, 6, 7) == M.MAV_RESULT_UNSUPPORTED, cmd
        assert time.monotonic() - sent < 1.0, f"ACK for {cmd} was slow"
    # COMMAND_INT too.
    conn.mav.command_int_send(
        1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 360664000, 1203700000, 0
    )
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_NAV_LAND)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    # Each ACK went to us, and the vehicle still answers implemented commands.
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert command(conn, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == (
        M.MAV_RESULT_ACCEPTED
    )
    version = expect(conn, "AUTOPILOT_VERSION", 5)
    for cap in ("MAVLINK2", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_C_CAST"):
        assert version.capabilities & getattr(M, "MAV_PROTOCOL_CAPABILITY_" + cap), cap


def attitude_rate(conn, sim_seconds):
    """ATTITUDE messages per simulated second over `sim_seconds` of time_boot_ms, and per wall
    second over the same messages."""
    first = expect(conn, "ATTITUDE", 5)
    wall0, t0, n, last = time.monotonic(), first.time_boot_ms, 0, first.time_boot_ms
    while last - t0 < sim_seconds * 1000:
        m = expect(conn, "ATTITUDE", 5)
        assert m.time_boot_ms > last, "time_boot_ms goes forward"
        n, last = n + 1, m.time_boot_ms
    return n / ((last - t0) / 1000), n / (time.monotonic() - wall0)


def test_message_interval_is_kept_on_the_vehicle_clock(start_sim):
    sim = start_sim(speedup=20)
    conn = sim.connect()
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 200_000) == (
        M.MAV_RESULT_ACCEPTED
    )
    # Drain what was queued under the old interval.
    expect(conn, "ATTITUDE", 5)
    time.sleep(0.2)
    while conn.recv_match(blocking=False) is not None:
        pass
    sim_rate, wall_rate = attitude_rate(conn, 20)
    print(f"ATTITUDE at {sim_rate:.3f} Hz of time_boot_ms, {wall_rate:.1f} Hz of wall time")
    assert abs(sim_rate - 5.0) <= 0.5, f"{sim_rate:.2f} Hz on time_boot_ms"
    # On the wall clock it is the speed-up times faster: the rate is not a wall-clock rate.
    assert wall_rate > 2.5 * 5.0, f"{wall_rate:.1f} Hz on the wall clock"

    # -1 stops the stream; 0 restores the default (4 Hz).
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1) == (
        M.MAV_RESULT_ACCEPTED
    )
    time.sleep(0.2)
    while conn.recv_match(blocking=False) is not None:
        pass
    # Two seconds of wall time is 40 simulated seconds: 200 messages at 5 Hz, none now.
    assert recv(conn, "ATTITUDE", 2.0) is None, "ATTITUDE still streams after -1"
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0) == (
        M.MAV_RESULT_ACCEPTED
    )
    sim_rate, _ = attitude_rate(conn, 10)
    assert abs(sim_rate - 4.0) <= 0.4, f"default {sim_rate:.2f} Hz"
    # A message the vehicle does not stream is refused.
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000) == (
        M.MAV_RESULT_DENIED
    )
