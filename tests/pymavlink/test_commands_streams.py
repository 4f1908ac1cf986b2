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


def cargo_version():
    """(major, minor, patch) of Cargo.toml's package version."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "Cargo.toml").read_text()
    return tuple(int(x) for x in re.search(r'^version = "(\d+)\.(\d+)\.(\d+)', text, re.M).groups())


def test_autopilot_version_is_the_project_version_as_dev(sim):
    # QGC reads flight_sw_version as ArduPilot does (major, minor, patch, type from the top
    # byte) and, for FIRMWARE_VERSION_TYPE_OFFICIAL only, nags that ArduPilot's latest stable
    # is newer: sailmpc's own number, typed DEV.
    _, conn = sim
    assert command(conn, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == (
        M.MAV_RESULT_ACCEPTED
    )
    v = expect(conn, "AUTOPILOT_VERSION", 5).flight_sw_version
    assert ((v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF) == cargo_version()
    assert v & 0xFF == M.FIRMWARE_VERSION_TYPE_DEV


def heartbeat_mode(conn):
    return expect(conn, "HEARTBEAT", 5, lambda h: h.get_srcComponent() == 1).custom_mode


def test_commands_are_decoded_as_ardupilot_rover_does(sim):
    _, conn = sim
    HOLD, LOITER, GUIDED = 4, 5, 15
    # DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED is DENIED and changes nothing.
    assert command(conn, M.MAV_CMD_DO_SET_MODE, 0, LOITER) == M.MAV_RESULT_DENIED
    assert heartbeat_mode(conn) == HOLD
    # DO_REPOSITION (COMMAND_INT, as QGC sends it): 0,0 is DENIED; outside GUIDED the
    # change-mode flag is needed.
    def reposition(flags, lat, lon):
        conn.mav.command_int_send(
            1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, 0, lat, lon, 0
        )
        return expect(conn, "COMMAND_ACK", 5, lambda a: a.command == M.MAV_CMD_DO_REPOSITION).result

    assert reposition(1, 0, 0) == M.MAV_RESULT_DENIED
    assert reposition(0, 360700000, 1203700000) == M.MAV_RESULT_DENIED
    assert heartbeat_mode(conn) == HOLD
    assert reposition(1, 360700000, 1203700000) == M.MAV_RESULT_ACCEPTED
    assert heartbeat_mode(conn) == GUIDED
    target = expect(conn, "NAV_CONTROLLER_OUTPUT", 5)
    # A yaw-only setpoint (position, velocity, acceleration, yaw rate ignored) with lat/lon 0
    # does not send the boat to 0,0: the distance to the target stays about 400 m.
    yaw_only = 0b1001_1111_1111
    conn.mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_INT, yaw_only, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0
    )
    time.sleep(0.5)
    while conn.recv_match(blocking=False) is not None:
        pass
    after = expect(conn, "NAV_CONTROLLER_OUTPUT", 5)
    assert abs(after.wp_dist - target.wp_dist) < 50, (target.wp_dist, after.wp_dist)
    # DO_SET_MISSION_CURRENT -1 ("keep the item") is ACCEPTED by the mission server, and an
    # item past the end FAILED, as the server's rule says.
    assert command(conn, M.MAV_CMD_DO_SET_MISSION_CURRENT, -1, 1) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_DO_SET_MISSION_CURRENT, 999, 0) == M.MAV_RESULT_FAILED
