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
  `@PARAM/param.pck?withdefaults=1` first, PARAM_REQUEST_LIST when that fails; missing indices
  are asked for again with PARAM_REQUEST_READ.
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
FTP_OPEN_FILE_RO, FTP_NAK = 4, 129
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


def phase_parameters(r):
    """FTP first, then the list; returns {component: count} of complete parameter sets."""
    name = b"@PARAM/param.pck?withdefaults=1"
    hdr = struct.pack("<HBBBBBBI", 0, 0, FTP_OPEN_FILE_RO, len(name), 0, 0, 0, 0)
    payload = hdr + name
    r.conn.mav.file_transfer_protocol_send(0, 1, M.MAV_COMP_ID_AUTOPILOT1,
                                           list(payload + bytes(251 - len(payload))))
    nak = r.wait("FTP", lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 1.0)
    assert nak is not None, "no FTP answer: QGC would wait for its FTP timeout"
    assert nak.payload[3] == FTP_NAK, "the parameter file is not served; QGC falls back"
    r.conn.mav.param_request_list_send(1, M.MAV_COMP_ID_ALL)
    seen, counts = {}, {}

    def complete():
        return counts and all(len(seen[c]) == n for c, n in counts.items())

    deadline = time.monotonic() + PHASE_LIMIT_S * 2
    quiet_since = time.monotonic()
    while not complete() and time.monotonic() < deadline:
        m = r.pump(0.05)
        if m is not None and m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 1:
            c = m.get_srcComponent()
            seen.setdefault(c, set()).add(m.param_index)
            counts[c] = m.param_count
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since > 1.0 and counts:
            # ParameterManager's wait timeout: ask for each missing index by number.
            for c, n in counts.items():
                for i in sorted(set(range(n)) - seen[c]):
                    r.conn.mav.param_request_read_send(1, c, b"", i)
                    r.retries["PARAM_REQUEST_READ"] = r.retries.get("PARAM_REQUEST_READ", 0) + 1
            quiet_since = time.monotonic()
    assert complete(), f"parameters incomplete: {({c: len(s) for c, s in seen.items()}, counts)}"
    return counts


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
    counts = run("parameters (FTP, then list)", phase_parameters)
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
