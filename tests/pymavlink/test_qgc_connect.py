"""QGroundControl's connect sequence replayed with pymavlink against `sailmpc sim`, phase by
phase as its source does it, each phase timed on the wall clock (target: under 2 s each, no
retries). Taken from mavlink/qgroundcontrol:

- src/Vehicle/InitialConnectStateMachine.cc: the states in order: AUTOPILOT_VERSION by
  MAV_CMD_REQUEST_MESSAGE (skipping PROTOCOL_VERSION for ArduPilot), the standard modes
  (REQUEST_MESSAGE AVAILABLE_MODES with param2 = mode index 1, src/Vehicle/StandardModes.cc),
  component information (REQUEST_MESSAGE COMPONENT_METADATA, then the deprecated
  COMPONENT_INFORMATION), parameters, mission, geofence and rally points (each only when
  AUTOPILOT_VERSION's capabilities have MISSION_FENCE / MISSION_RALLY:
  GeoFenceManager::supported, RallyPointManager::supported).
- src/FactSystem/ParameterManager.cc: for ArduPilot, MAVLink FTP of
  `@PARAM/param.pck?withdefaults=1` first (PARAM_REQUEST_LIST only when that fails), by
  src/Vehicle/FTPManager.cc's download: OpenFileRO, BurstReadFile of 239 bytes from the
  expected offset (again after each burst_complete) until the EOF NAK, ReadFile for any hole,
  then ResetSessions; each request's sequence number is one past the last reply's, and a
  reply older than the one expected is ignored.
- src/MissionManager/PlanManager.cc: MISSION_REQUEST_LIST, MISSION_REQUEST_INT for each seq
  (1500 ms for the count, 250 ms per item, then asked again), MISSION_ACK.
- src/FirmwarePlugin/APM/APMFirmwarePlugin.cc, initializeStreamRates: REQUEST_DATA_STREAM for
  seven groups at QGC's default rates, then SET_MESSAGE_INTERVAL HOME_POSITION and
  EXTENDED_SYS_STATE at 1 s. QGC runs it again whenever it has seen no HOME_POSITION or no
  BATTERY_STATUS for 10 s.

A request QGC sends through Vehicle::requestMessage completes with the COMMAND_ACK (a failed
result ends the phase at once) and, when accepted, the message; the replay waits the same way.
"""

import struct
import time

from pymavlink import mavutil

from conftest import gcs_heartbeat

M = mavutil.mavlink

# QGC's timeouts (PlanManager.h) and the bound this test holds every phase to.
ACK_TIMEOUT_S, ITEM_TIMEOUT_S, MAX_RETRIES = 1.5, 0.25, 5
PHASE_LIMIT_S = 2.0
# QGC's APMMavlinkStreamRateSettings defaults, Hz.
QGC_STREAM_RATES = [
    (M.MAV_DATA_STREAM_RAW_SENSORS, 2), (M.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (M.MAV_DATA_STREAM_RC_CHANNELS, 2), (M.MAV_DATA_STREAM_POSITION, 3),
    (M.MAV_DATA_STREAM_EXTRA1, 10), (M.MAV_DATA_STREAM_EXTRA2, 10),
    (M.MAV_DATA_STREAM_EXTRA3, 3),
]
FTP_RESET_SESSIONS, FTP_OPEN_FILE_RO, FTP_READ_FILE, FTP_BURST_READ_FILE = 2, 4, 5, 15
FTP_ACK, FTP_NAK, FTP_ERR_EOF = 128, 129, 6
FTP_TIMEOUT_S = 1.0
# COMPONENT_METADATA and the deprecated COMPONENT_INFORMATION: not in pymavlink 2.4.50.
MSG_ID_COMPONENT_METADATA, MSG_ID_COMPONENT_INFORMATION = 397, 395


class Replay:
    """The client side of one connection: messages seen so far are kept, so a phase finds a
    message that came in while it was still sending; a heartbeat goes out every second."""

    def __init__(self, conn):
        self.conn = conn
        self.next_hb = 0.0
        self.retries = {}

    def pump(self, timeout):
        now = time.monotonic()
        if now >= self.next_hb:
            gcs_heartbeat(self.conn)
            self.next_hb = now + 1.0
        return self.conn.recv_match(blocking=True, timeout=timeout)

    def wait(self, what, cond, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.pump(min(0.05, max(0.0, deadline - time.monotonic())))
            if m is not None and cond(m):
                return m
        return None

    def request_message(self, msg_id, param2=0.0, want=None):
        """Vehicle::requestMessage: COMMAND_LONG REQUEST_MESSAGE to the autopilot; returns
        (ack result, the message or None). An unacked command is sent again (QGC retries)."""
        for attempt in range(3):
            self.conn.mav.command_long_send(1, M.MAV_COMP_ID_AUTOPILOT1, M.MAV_CMD_REQUEST_MESSAGE,
                                            attempt, msg_id, param2, 0, 0, 0, 0, 0)
            ack = self.wait("ack", lambda m: m.get_type() == "COMMAND_ACK"
                            and m.command == M.MAV_CMD_REQUEST_MESSAGE, 1.0)
            if ack is not None:
                break
            self.retries[f"REQUEST_MESSAGE {msg_id}"] = attempt + 1
        assert ack is not None, f"REQUEST_MESSAGE {msg_id} never acked"
        if ack.result != M.MAV_RESULT_ACCEPTED or want is None:
            return ack.result, None
        msg = self.wait(want, lambda m: m.get_type() == want
                        and m.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1, 1.0)
        return ack.result, msg


def phase_autopilot_version(r):
    result, version = r.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, want="AUTOPILOT_VERSION")
    assert result == M.MAV_RESULT_ACCEPTED and version is not None
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, "QGC then uses _INT"
    return version


def phase_standard_modes(r):
    result, _ = r.request_message(M.MAVLINK_MSG_ID_AVAILABLE_MODES, 1, want="AVAILABLE_MODES")
    # ArduPilot Rover 4.5 does not know AVAILABLE_MODES either; a refusal ends the phase.
    return result


def phase_component_information(r):
    results = []
    for msg_id in (MSG_ID_COMPONENT_METADATA, MSG_ID_COMPONENT_INFORMATION):
        result, _ = r.request_message(msg_id)
        results.append(result)
        if result == M.MAV_RESULT_ACCEPTED:
            break
    return results


class QgcFtp:
    """FTPManager's side of one download: its sequence numbering and its old-reply filter."""

    def __init__(self, r):
        self.r = r
        self.expected = 0  # _expectedIncomingSeqNumber

    def request(self, opcode, session=0, offset=0, size=0, data=b""):
        seq = (self.expected + 1) & 0xFFFF  # outgoing is one past the last incoming
        self.expected = (self.expected + 2) & 0xFFFF
        hdr = struct.pack("<HBBBBBBI", seq, session, opcode, size or len(data), 0, 0, 0, offset)
        payload = hdr + data
        self.r.conn.mav.file_transfer_protocol_send(0, 1, M.MAV_COMP_ID_AUTOPILOT1,
                                                    list(payload + bytes(251 - len(payload))))

    def reply(self, req_opcode):
        """The next reply to `req_opcode` that is not older than expected, as a dict."""
        def fresh(m):
            if m.get_type() != "FILE_TRANSFER_PROTOCOL" or m.get_srcSystem() != 1:
                return False
            seq, _, _, _, req, _, _, _ = struct.unpack("<HBBBBBBI", bytes(m.payload[:12]))
            old = ((self.expected - 1) - seq) & 0xFFFF < 0x7FFF
            return req == req_opcode and not old
        m = self.r.wait("FTP", fresh, FTP_TIMEOUT_S)
        assert m is not None, f"no FTP answer to opcode {req_opcode}: QGC would time out"
        seq, session, opcode, size, _, burst, _, offset = struct.unpack(
            "<HBBBBBBI", bytes(m.payload[:12]))
        return dict(seq=seq, session=session, opcode=opcode, size=size, burst=burst,
                    offset=offset, data=bytes(m.payload[12:12 + size]))


def phase_parameters(r):
    """FTPManager's download of the parameter file, parsed; returns {component: count}."""
    from pymavlink import mavftp

    ftp = QgcFtp(r)
    ftp.request(FTP_OPEN_FILE_RO, data=b"@PARAM/param.pck?withdefaults=1")
    opened = ftp.reply(FTP_OPEN_FILE_RO)
    assert (opened["opcode"], opened["size"]) == (FTP_ACK, 4), f"the file does not open: {opened}"
    session, expected_offset, holes = opened["session"], 0, []
    data = bytearray()
    ftp.request(FTP_BURST_READ_FILE, session, expected_offset, 239)
    while True:
        rep = ftp.reply(FTP_BURST_READ_FILE)
        if rep["opcode"] == FTP_NAK:
            assert rep["data"][:1] == bytes([FTP_ERR_EOF]), f"burst failed: {rep}"
            if rep["seq"] == ftp.expected:
                break
            # An EOF out of sequence: data is missing; burst again from the expected offset.
            ftp.expected = rep["seq"]
            r.retries["BurstReadFile after an early EOF"] = 1
            ftp.request(FTP_BURST_READ_FILE, session, expected_offset, 239)
            continue
        if rep["offset"] > expected_offset:
            holes.append((expected_offset, rep["offset"] - expected_offset))
        elif rep["offset"] < expected_offset:
            continue
        data[rep["offset"]:rep["offset"] + rep["size"]] = rep["data"]
        expected_offset = rep["offset"] + rep["size"]
        if rep["burst"]:
            ftp.expected = rep["seq"]
            ftp.request(FTP_BURST_READ_FILE, session, expected_offset, 239)
        else:
            ftp.expected = (rep["seq"] + 1) & 0xFFFF
    for offset, missing in holes:
        r.retries[f"ReadFile {offset}"] = 1
        ftp.request(FTP_READ_FILE, session, offset, min(239, missing))
        rep = ftp.reply(FTP_READ_FILE)
        data[offset:offset + rep["size"]] = rep["data"]
    ftp.request(FTP_RESET_SESSIONS)
    assert ftp.reply(FTP_RESET_SESSIONS)["opcode"] == FTP_ACK
    pdata = mavftp.MAVFTP.ftp_param_decode(bytes(data))
    assert pdata is not None and pdata.params, f"param.pck does not parse ({len(data)} bytes)"
    return {M.MAV_COMP_ID_AUTOPILOT1: len(pdata.params)}


def download_plan(r, mission_type):
    """PlanManager's read: the list, every item by MISSION_REQUEST_INT, the ACK."""
    for attempt in range(MAX_RETRIES + 1):
        r.conn.mav.mission_request_list_send(1, M.MAV_COMP_ID_AUTOPILOT1, mission_type)
        count = r.wait("count", lambda m: m.get_type() == "MISSION_COUNT"
                       and m.mission_type == mission_type, ACK_TIMEOUT_S)
        if count is not None:
            break
        r.retries[f"MISSION_REQUEST_LIST {mission_type}"] = attempt + 1
    assert count is not None, f"no MISSION_COUNT for type {mission_type}"
    for seq in range(count.count):
        for attempt in range(MAX_RETRIES + 1):
            r.conn.mav.mission_request_int_send(1, M.MAV_COMP_ID_AUTOPILOT1, seq, mission_type)
            item = r.wait("item", lambda m: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq,
                          ITEM_TIMEOUT_S)
            if item is not None:
                break
            r.retries[f"MISSION_REQUEST_INT {seq}"] = attempt + 1
        assert item is not None, f"item {seq} never came"
    r.conn.mav.mission_ack_send(1, M.MAV_COMP_ID_AUTOPILOT1, M.MAV_MISSION_ACCEPTED, mission_type)
    return count.count


def phase_stream_rates(r):
    for stream, rate in QGC_STREAM_RATES:
        r.conn.mav.request_data_stream_send(1, M.MAV_COMP_ID_AUTOPILOT1, stream, rate, 1)
    results = {}
    for msg_id in (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
        r.conn.mav.command_long_send(1, M.MAV_COMP_ID_AUTOPILOT1, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                     0, msg_id, 1_000_000, 0, 0, 0, 0, 0)
        ack = r.wait("ack", lambda m: m.get_type() == "COMMAND_ACK"
                     and m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL, 1.0)
        assert ack is not None, f"SET_MESSAGE_INTERVAL {msg_id} not acked"
        results[msg_id] = ack.result
    assert results[M.MAVLINK_MSG_ID_HOME_POSITION] == M.MAV_RESULT_ACCEPTED
    home = r.wait("home", lambda m: m.get_type() == "HOME_POSITION", 1.5)
    assert home is not None, "HOME_POSITION does not stream: QGC would re-initialize every 10 s"
    return results


def test_qgroundcontrols_connect_sequence_completes_phase_by_phase(sim):
    s, conn = sim
    r = Replay(conn)
    timings = []

    def run(name, fn, *args):
        t0 = time.monotonic()
        out = fn(r, *args)
        timings.append((name, time.monotonic() - t0, out))
        return out

    version = run("AUTOPILOT_VERSION", phase_autopilot_version)
    run("standard modes", phase_standard_modes)
    run("component information", phase_component_information)
    counts = run("parameters (FTP)", phase_parameters)
    n_items = run("mission", download_plan, M.MAV_MISSION_TYPE_MISSION)
    fence = version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    rally = version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    if fence:
        run("geofence", download_plan, M.MAV_MISSION_TYPE_FENCE)
    if rally:
        run("rally points", download_plan, M.MAV_MISSION_TYPE_RALLY)
    run("stream rates", phase_stream_rates)
    # Within QGC's 10 s window it must see HOME_POSITION again and BATTERY_STATUS, or it runs
    # initializeStreamRates again; this vehicle models no battery (as ArduPilot without a
    # battery monitor), so the second does not come, and QGC repeats its (idempotent) stream
    # requests every 10 s. Measured here rather than assumed.
    battery = r.wait("battery", lambda m: m.get_type() == "BATTERY_STATUS", 1.5)

    for name, seconds, out in timings:
        if name == "AUTOPILOT_VERSION":
            out = f"capabilities {out.capabilities:#x}, flight_sw_version {out.flight_sw_version:#010x}"
        print(f"QGC phase {name:<28} {seconds * 1000:7.1f} ms  {out}")
    print(f"fence phase {'run' if fence else 'skipped (no MISSION_FENCE capability)'}, "
          f"rally {'run' if rally else 'skipped (no MISSION_RALLY capability)'}; "
          f"BATTERY_STATUS {'seen' if battery else 'not sent'}; retries {r.retries or 'none'}")
    assert counts.get(M.MAV_COMP_ID_AUTOPILOT1, 0) > 0, counts
    assert n_items == 5, "the scenario's home and four points"
    assert not r.retries, f"QGC would have had to retry: {r.retries}"
    slow = [(n, round(t, 2)) for n, t, _ in timings if t > PHASE_LIMIT_S]
    assert not slow, f"phases over {PHASE_LIMIT_S} s: {slow}"
