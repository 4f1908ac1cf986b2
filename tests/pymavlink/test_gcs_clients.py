"""What real ground stations expect of the vehicle and now get (issue 14), seen by a client:

- MAVLink FTP serves `@PARAM/param.pck` as ArduPilot's GCS_FTP and AP_Filesystem_Param do, so
  MAVProxy (without `set param_ftp 0`) gets every parameter in one burst; other files are NAKed
  at once as ArduPilot answers a missing file;
- GPS_RAW_INT streams (3D fix, satellites) and follows SET_MESSAGE_INTERVAL;
- SYS_STATUS carries the sensor bits MAVSDK's health checks read;
- HOME_POSITION streams once SET_MESSAGE_INTERVAL asks for it;
- REQUEST_DATA_STREAM sets one group's messages only (ArduPilot Rover's groups).

Rates are measured on the vehicle's clock (the messages' own time fields), since the sim runs
faster than real time."""

import struct
import time

from pymavlink import mavutil

from conftest import cli_param_names, command, expect, recv

M = mavutil.mavlink

OP_OPEN_FILE_RO, OP_ACK, OP_NAK = 4, 128, 129
ERR_FILE_NOT_FOUND = 10


def ftp_send(conn, seq, session, opcode, data=b"", offset=0):
    hdr = struct.pack("<HBBBBBBI", seq, session, opcode, len(data), 0, 0, 0, offset)
    payload = hdr + data
    conn.mav.file_transfer_protocol_send(0, 1, 1, list(payload + bytes(251 - len(payload))))


def ftp_parse(m):
    seq, session, opcode, size, req_opcode, burst, _, offset = struct.unpack(
        "<HBBBBBBI", bytes(m.payload[:12])
    )
    return dict(seq=seq, session=session, opcode=opcode, size=size, req_opcode=req_opcode,
                burst_complete=burst, offset=offset, data=bytes(m.payload[12:12 + size]))


def test_ftp_opens_the_parameter_file_at_once_and_naks_a_missing_one(sim):
    _, conn = sim
    t0 = time.monotonic()
    ftp_send(conn, 17, 3, OP_OPEN_FILE_RO, b"@PARAM/param.pck")
    m = expect(conn, "FILE_TRANSFER_PROTOCOL", 2.0)
    dt = time.monotonic() - t0
    r = ftp_parse(m)
    print(f"FTP open ACK after {dt * 1000:.1f} ms: {r}")
    assert dt < 0.5, dt
    assert (m.target_system, m.target_component) == (255, 190), "addressed to the asker"
    assert (r["seq"], r["session"]) == (18, 3)
    assert (r["opcode"], r["req_opcode"], r["size"]) == (OP_ACK, OP_OPEN_FILE_RO, 4)
    # ArduPilot's stat estimate: 12 bytes a parameter.
    assert struct.unpack("<I", r["data"])[0] == 12 * len(cli_param_names())
    ftp_send(conn, 30, 4, OP_OPEN_FILE_RO, b"@PARAM/missing.pck")
    r = ftp_parse(expect(conn, "FILE_TRANSFER_PROTOCOL", 2.0))
    assert (r["seq"], r["opcode"], r["data"]) == (31, OP_NAK, bytes([ERR_FILE_NOT_FOUND]))


def _mavftp_get_params(conn):
    """`@PARAM/param.pck?withdefaults=1` by pymavlink's own FTP client (mavftp.MAVFTP, as
    `mavftp.py getparams` runs it), decoded by its own parser; (raw bytes, ParamData, s)."""
    from pymavlink import mavftp

    ftp = mavftp.MAVFTP(conn, target_system=1, target_component=1)
    got = {}

    def done(fh):
        got["data"] = None if fh is None else fh.read()

    t0 = time.monotonic()
    ret = ftp.cmd_get(["@PARAM/param.pck?withdefaults=1", "-"], callback=done)
    assert ret.error_code == mavftp.FtpError.Success, ret
    ret = ftp.process_ftp_reply("get", timeout=10)
    dt = time.monotonic() - t0
    assert ret.error_code == mavftp.FtpError.Success, ret
    data = got.get("data")
    assert data, "no file"
    pdata = mavftp.MAVFTP.ftp_param_decode(data)
    assert pdata is not None, "param.pck does not decode"
    print(f"pymavlink mavftp: {len(data)} bytes, {len(pdata.params)} parameters in {dt:.2f} s")
    return data, pdata, dt


def test_pymavlinks_mavftp_downloads_param_pck_matching_param_value(sim):
    """The file pymavlink downloads has every parameter in PARAM_VALUE's order, with
    PARAM_VALUE's value and type; a parameter set away from its default carries the default
    (the value it had before), the others keep theirs."""
    _, conn = sim
    names = cli_param_names()
    _, before, _ = _mavftp_get_params(conn)
    defaults_before = {n.decode(): d for n, d, _ in before.defaults}
    assert defaults_before["RUD_MAX"] == 35.0, "at its default: the value"
    conn.mav.param_set_send(1, 1, b"RUD_MAX", 30.0, M.MAV_PARAM_TYPE_REAL32)
    echo = expect(conn, "PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "RUD_MAX")
    assert echo.param_value == 30.0, echo
    data, pdata, _ = _mavftp_get_params(conn)
    assert struct.unpack("<HHH", data[:6]) == (0x671C, len(names), len(names))
    assert [n.decode() for n, _, _ in pdata.params] == names

    # The same parameters by the parameter protocol.
    conn.mav.param_request_list_send(1, 1)
    values = {}
    deadline = time.monotonic() + 10
    while len(values) < len(names) and time.monotonic() < deadline:
        m = recv(conn, "PARAM_VALUE", deadline - time.monotonic())
        if m is not None and m.get_srcComponent() == 1:
            values[m.param_id] = (m.param_value, m.param_type)
    assert len(values) == len(names), sorted(set(names) - set(values))
    ftp_types = {M.MAV_PARAM_TYPE_REAL32: 4, M.MAV_PARAM_TYPE_INT32: 3}
    for (name, v, ptype), (dname, d, _) in zip(pdata.params, pdata.defaults):
        name = name.decode()
        assert dname.decode() == name
        value, wire_type = values[name]
        assert v == value, (name, v, value)
        assert ptype == ftp_types[wire_type], (name, ptype, wire_type)
        assert d == defaults_before[name], (name, d, defaults_before[name])
    assert values["RUD_MAX"][0] == 30.0


def _mavproxy_fetch(tmp_path, cmd_line=None, timeout=30):
    """MAVProxy as the README runs it (`sim --gcs udpout:...`, `mavproxy.py --master=udpin:...`
    and nothing else: MAVProxy fetches the parameters by itself once it detects the vehicle,
    FTP first), with `--cmd=cmd_line` if given. Returns (output, seconds from the line
    "Detected vehicle" to "Received N parameters"), each line stamped as it is read."""
    import os
    import re
    import signal
    import subprocess
    import threading

    from conftest import BIN, REPO, _die_with_parent, free_udp_port
    from test_mavproxy import mavproxy_exe

    port = free_udp_port()
    sim = subprocess.Popen(
        [str(BIN), "sim", "--quiet", "--no-noise", "--speedup", "10",
         "--gcs", f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "out"),
         "--state-dir", str(tmp_path / "state")],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent)
    cmd = [mavproxy_exe(), f"--master=udpin:127.0.0.1:{port}", "--non-interactive", "--no-state"]
    if cmd_line:
        cmd.append(f"--cmd={cmd_line}")
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        stdin=subprocess.DEVNULL, start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines = []  # (time read, line)
    reader = threading.Thread(
        target=lambda: [lines.append((time.monotonic(), l.rstrip("\n"))) for l in proc.stdout],
        daemon=True)
    reader.start()
    first = lambda pat: next((t for t, l in list(lines) if re.search(pat, l)), None)  # noqa: E731
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if first(r"Received \d+ parameters") is not None:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        reader.join(timeout=5)
        sim.kill()
        sim.wait()
    out = "\n".join(l for _, l in lines)
    start, end = first("Detected vehicle 1:1"), first(r"Received \d+ parameters")
    assert start is not None and end is not None, out
    return out, end - start


def test_mavproxy_fetches_parameters_without_param_ftp_0_at_once(tmp_path):
    """MAVProxy downloads `@PARAM/param.pck?withdefaults=1` over MAVLink FTP on a parameter
    tick (1 s) after detecting the vehicle, in one burst. With the FTP NAK it fell back to the
    list on the next tick: 2.00-2.10 s over 3 runs. With the file served: 0.39-1.01 s over 8
    runs, the spread being where MAVProxy's tick falls. The bound is the target, 2 s."""
    out, seconds = _mavproxy_fetch(tmp_path)
    print(f"MAVProxy parameters (FTP tried first): {seconds:.2f} s after detecting the vehicle")
    assert "FTP: request timed out" not in out, out
    assert f"Received {len(cli_param_names())} parameters (ftp)" in out, out
    assert seconds < 2.0, seconds


def test_gps_raw_int_streams_a_3d_fix_and_follows_set_message_interval(sim):
    _, conn = sim
    g = expect(conn, "GPS_RAW_INT", 10, lambda m: m.lat != 0, "GPS_RAW_INT with a position")
    assert g.fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert g.satellites_visible == 12, "the emulated receiver's count"
    assert abs(g.lat - 360_664_000) < 100_000 and abs(g.lon - 1_203_700_000) < 100_000
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, 24, 200_000) == M.MAV_RESULT_ACCEPTED
    times = []
    expect(conn, "GPS_RAW_INT", 5)
    while len(times) < 11:
        times.append(expect(conn, "GPS_RAW_INT", 5).time_usec)
    period = (times[-1] - times[0]) / 10 / 1e6
    assert abs(period - 0.2) < 0.03, f"{period} s on the vehicle clock"


def test_sys_status_has_the_bits_mavsdk_checks(sim):
    _, conn = sim
    needed = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
              | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
              | M.MAV_SYS_STATUS_PREARM_CHECK)
    s = expect(conn, "SYS_STATUS", 10, lambda m: (m.onboard_control_sensors_health & needed) == needed,
               "SYS_STATUS healthy for MAVSDK's health_all_ok and is_armable")
    assert s.onboard_control_sensors_present & (needed | M.MAV_SYS_STATUS_AHRS) == (needed | M.MAV_SYS_STATUS_AHRS)
    assert s.onboard_control_sensors_enabled == s.onboard_control_sensors_present
    # No RC receiver and no battery model: not claimed.
    assert not s.onboard_control_sensors_present & (M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
                                                    | M.MAV_SYS_STATUS_SENSOR_BATTERY)


def test_home_position_streams_once_asked_for(sim):
    _, conn = sim
    # Wait for the fix that sets home, then ask as MAVSDK's set_rate_home does.
    expect(conn, "GLOBAL_POSITION_INT", 10)
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, 242, 1_000_000) == M.MAV_RESULT_ACCEPTED
    times = [expect(conn, "HOME_POSITION", 5).time_usec for _ in range(4)]
    periods = [(b - a) / 1e6 for a, b in zip(times, times[1:])]
    assert all(abs(p - 1.0) < 0.1 for p in periods), periods
    h = expect(conn, "HOME_POSITION", 5)
    assert abs(h.latitude - 360_664_000) < 100_000
    assert command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, 242, -1) == M.MAV_RESULT_ACCEPTED
    # One may be in flight; none after that (1 s of vehicle time is 0.1 s of wall time).
    recv(conn, "HOME_POSITION", 0.3)
    assert recv(conn, "HOME_POSITION", 1.0) is None


def _rates_hz(conn, vehicle_s=4.0, timeout=10.0):
    """Messages per second of vehicle time by type, over `vehicle_s` s read off ATTITUDE's and
    GLOBAL_POSITION_INT's time_boot_ms (messages without a time field are counted between)."""
    counts, first, last = {}, None, None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.5)
        if m is None:
            continue
        t = getattr(m, "time_boot_ms", None) if m.get_type() in ("ATTITUDE", "GLOBAL_POSITION_INT") else None
        if t is not None:
            first = t if first is None else first
            last = t
        if first is not None:
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        if first is not None and (last - first) / 1e3 >= vehicle_s:
            break
    span = (last - first) / 1e3
    return {k: v / span for k, v in counts.items()}


def test_request_data_stream_sets_each_groups_own_rates(sim):
    _, conn = sim
    expect(conn, "ATTITUDE", 10)
    # Seven groups in a row, as QGroundControl asks an ArduPilot vehicle; EXTRA3 last.
    for stream, hz in [(M.MAV_DATA_STREAM_RAW_SENSORS, 2), (M.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
                       (M.MAV_DATA_STREAM_RC_CHANNELS, 2), (M.MAV_DATA_STREAM_POSITION, 4),
                       (M.MAV_DATA_STREAM_EXTRA1, 10), (M.MAV_DATA_STREAM_EXTRA2, 8),
                       (M.MAV_DATA_STREAM_EXTRA3, 1)]:
        conn.mav.request_data_stream_send(1, 1, stream, hz, 1)
    # Let the requests land (0.3 s of wall time is 3 s of vehicle time), then measure.
    recv(conn, "NO_SUCH_MESSAGE", 0.3)
    r = _rates_hz(conn, vehicle_s=10.0)
    print({k: round(v, 2) for k, v in sorted(r.items())})
    assert abs(r["ATTITUDE"] - 10) < 1, "EXTRA1 at 10 Hz, not EXTRA3's 1 Hz"
    assert abs(r["VFR_HUD"] - 8) < 1, "EXTRA2 at 8 Hz"
    assert abs(r["GLOBAL_POSITION_INT"] - 4) < 0.5, "POSITION at 4 Hz"
    for m in ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"):
        assert abs(r[m] - 2) < 0.5, f"{m}: EXTENDED_STATUS at 2 Hz"
    assert abs(r["WIND"] - 1) < 0.3, "EXTRA3 at 1 Hz"
    # (SERVO_OUTPUT_RAW, RC_CHANNELS, only streams once the controller drives the servos.)


def test_mission_planners_connect_sequence_completes_phase_by_phase(sim):
    """Mission Planner's connect as ArduPilot/MissionPlanner's source does it, each phase timed
    (target under 2 s, no retries): MAVLinkInterface.OpenBg waits for two HEARTBEATs of
    component 1, sends its STATUSTEXT "Mission Planner <version>", asks for AUTOPILOT_VERSION
    (getVersion; here with MAV_CMD_REQUEST_MESSAGE, the command in getVersion's body was not
    checked) and DO_SEND_BANNER without waiting for its ACK; getParamListMavftp tries MAVLink
    FTP only when AUTOPILOT_VERSION has MAV_PROTOCOL_CAPABILITY_FTP, then PARAM_REQUEST_LIST to
    the vehicle's component (whole-list retry after 4 s of silence); MainV2.doConnect reads
    rally and fence points only when RALLY_TOTAL > 0 / FENCE_TOTAL > 1 are parameters;
    CurrentState requests the seven stream groups (EXTENDED_STATUS, POSITION, EXTRA1-3,
    RAW_SENSORS, RC_CHANNELS); the Flight Plan's "Read" downloads the mission."""
    from test_qgc_connect import Replay, download_plan

    _, conn = sim
    r = Replay(conn)
    timings = []

    def phase(name, fn):
        t0 = time.monotonic()
        out = fn()
        timings.append((name, time.monotonic() - t0, out))
        return out

    def two_heartbeats():
        # The first came while the fixture connected; the vehicle beats at 1 Hz.
        seen = 1
        while seen < 2:
            hb = r.wait("HEARTBEAT", lambda m: m.get_type() == "HEARTBEAT"
                        and m.get_srcComponent() == 1 and m.type != M.MAV_TYPE_GCS, 2.5)
            assert hb is not None, "Mission Planner waits for 2 heartbeats of component 1"
            seen += 1
        return hb.type

    def version_and_banner():
        conn.mav.statustext_send(M.MAV_SEVERITY_INFO, b"Mission Planner 1.3.82")
        result, version = r.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                            want="AUTOPILOT_VERSION")
        assert version is not None, result
        conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SEND_BANNER, 0, 0, 0, 0, 0, 0, 0, 0)
        return version.capabilities

    def parameters(capabilities):
        assert not capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP, "MP would try FTP first"
        conn.mav.param_request_list_send(1, 1)
        got, total = {}, None
        deadline = time.monotonic() + 4.0  # MP re-requests the whole list after 4 s
        while (total is None or len(got) < total) and time.monotonic() < deadline:
            m = r.pump(0.05)
            if m is not None and m.get_type() == "PARAM_VALUE" and m.get_srcComponent() == 1:
                got[m.param_index] = m.param_id
                total = m.param_count
        assert total is not None and len(got) == total, f"{len(got)} of {total}: MP would retry"
        return got

    vehicle_type = phase("two HEARTBEATs", two_heartbeats)
    capabilities = phase("AUTOPILOT_VERSION, banner", version_and_banner)
    params = phase("parameters (list)", lambda: parameters(capabilities))
    names = set(params.values())
    fence = "FENCE_TOTAL" in names
    rally = "RALLY_TOTAL" in names

    def streams():
        for stream, rate in [(M.MAV_DATA_STREAM_EXTENDED_STATUS, 2), (M.MAV_DATA_STREAM_POSITION, 2),
                             (M.MAV_DATA_STREAM_EXTRA1, 4), (M.MAV_DATA_STREAM_EXTRA2, 4),
                             (M.MAV_DATA_STREAM_EXTRA3, 2), (M.MAV_DATA_STREAM_RAW_SENSORS, 2),
                             (M.MAV_DATA_STREAM_RC_CHANNELS, 2)]:
            conn.mav.request_data_stream_send(1, 1, stream, rate, 1)
        # The HUD needs ATTITUDE (EXTRA1) and the map GLOBAL_POSITION_INT (POSITION).
        seen = set()
        deadline = time.monotonic() + 2.0
        while seen != {"ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"} and time.monotonic() < deadline:
            m = r.pump(0.05)
            if m is not None and m.get_type() in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"):
                seen.add(m.get_type())
        return sorted(seen)

    streamed = phase("stream requests", streams)
    items = phase("Flight Plan Read (mission)", lambda: download_plan(r, M.MAV_MISSION_TYPE_MISSION))
    for name, seconds, out in timings:
        shown = f"{len(out)} parameters" if name.startswith("parameters") else (
            f"{out:#x}" if name.startswith("AUTOPILOT") else out)
        print(f"Mission Planner phase {name:<28} {seconds * 1000:7.1f} ms  {shown}")
    print(f"fence read {'run' if fence else 'skipped (no FENCE_TOTAL)'}, "
          f"rally read {'run' if rally else 'skipped (no RALLY_TOTAL)'}; retries {r.retries or 'none'}")
    assert vehicle_type == M.MAV_TYPE_GROUND_ROVER or vehicle_type == M.MAV_TYPE_SURFACE_BOAT
    assert streamed == ["ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"]
    assert items == 5
    assert not r.retries, r.retries
    slow = [(n, round(t, 2)) for n, t, _ in timings if t > 2.0]
    assert not slow, f"phases over 2 s: {slow}"
