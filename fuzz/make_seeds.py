"""Writes the fuzz targets' seed corpus, fuzz/corpus/<target>/seed-*: a few valid sessions,
each in both input forms of fuzz/src/lib.rs (raw bytes, and records framed by the target).

Run with the pymavlink of ./test.sh's .venv: .venv/bin/python fuzz/make_seeds.py
"""

import hashlib
import os
import struct

from pymavlink.dialects.v20 import ardupilotmega as mav

HERE = os.path.dirname(os.path.abspath(__file__))
# Must match GCS_IDS and VEHICLE_IDS in fuzz/src/lib.rs (a record's id byte indexes them).
GCS_IDS = [0, 11, 20, 21, 23, 39, 40, 41, 43, 44, 45, 47, 51, 66, 73, 75, 76, 86, 256]
VEHICLE_IDS = [0, 2, 30, 32, 33, 36, 77, 168, 242, 251, 253]


def link(src_system, src_component, key=None):
    m = mav.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = 300_000_000_000
    return m


def frames(m, msgs):
    return [msg.pack(m) for msg in msgs]


def records(fs, ids):
    """The same frames as records [id index] [system] [component] [length] payload."""
    out = bytearray([0x01])
    for f in fs:
        n = f[1]
        msg_id = f[7] | f[8] << 8 | f[9] << 16
        out += bytes([ids.index(msg_id), f[5], f[6], n]) + f[10 : 10 + n]
    return bytes(out)


def write(target, name, fs, ids):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, f"seed-{name}-raw"), "wb") as fh:
        fh.write(b"\x00" + b"".join(fs))
    if ids is not None:
        with open(os.path.join(d, f"seed-{name}-records"), "wb") as fh:
            fh.write(records(fs, ids))


def gcs_session():
    """A ground station: heartbeat, a two-waypoint upload, parameters, arm, AUTO."""
    g = link(255, 190)
    lat, lon = 360664000, 1203700000
    def item(seq, dlat, dlon):
        frame = 0 if seq == 0 else 3
        return mav.MAVLink_mission_item_int_message(
            1, 1, seq, frame, 16, 0, 1, 0, 10, 0, 0, lat + dlat, lon + dlon, 0, 0
        )

    return frames(
        g,
        [
            mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
            mav.MAVLink_mission_count_message(1, 1, 3, 0),
            item(0, 0, 0),
            item(1, 8983, 11113),
            item(2, 17966, 0),
            mav.MAVLink_param_set_message(1, 1, b"MPC_N", 12.0, 9),
            mav.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1),
            mav.MAVLink_param_request_list_message(1, 1),
            mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0),
            mav.MAVLink_mission_request_list_message(1, 1, 0),
            mav.MAVLink_mission_request_int_message(1, 1, 1, 0),
            mav.MAVLink_mission_ack_message(1, 1, 0, 0),
            mav.MAVLink_command_long_message(1, 1, 511, 0, 33, 100000, 0, 0, 0, 0, 0),
            mav.MAVLink_set_mode_message(1, 1, 11),
        ],
    )


def gcs_controllers():
    """Each controller (CTRL_TYPE) and some tuning, then a one-waypoint mission in AUTO."""
    g = link(255, 190)
    lat, lon = 360664000, 1203700000
    param = lambda name, value: mav.MAVLink_param_set_message(1, 1, name, value, 9)
    msgs = [mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)]
    for kind in (1.0, 2.0, 3.0):
        msgs.append(param(b"CTRL_TYPE", kind))
    msgs += [
        param(b"MPC_T", 0.2),
        param(b"RUD_MAX", 20.0),
        param(b"SAIL_ANGLE_MIN", 10.0),
        param(b"WP_RADIUS", 5.0),
        mav.MAVLink_mission_count_message(1, 1, 2, 0),
    ]
    for seq, dlat in ((0, 0), (1, 9000)):
        msgs.append(
            mav.MAVLink_mission_item_int_message(
                1, 1, seq, 0 if seq == 0 else 3, 16, 0, 1, 0, 10, 0, 0, lat + dlat, lon, 0, 0
            )
        )
    msgs += [
        mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0),
    ]
    return frames(g, msgs)


def vehicle_session():
    """A flight controller: heartbeat, the streams the estimator folds, a lockstep marker."""
    v = link(1, 1)
    msgs = []
    for k in range(3):
        t = 1000 + 100 * k
        msgs += [
            mav.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3),
            mav.MAVLink_system_time_message(1_700_000_000_000_000 + t * 1000, t),
            mav.MAVLink_attitude_message(t, 0.05, 0.0, 1.2 + 0.01 * k, 0.01, 0.0, 0.02),
            mav.MAVLink_global_position_int_message(
                t, 360664000 + 30 * k, 1203700000 + 40 * k, 0, 0, 150, 200, 0, 6900
            ),
            mav.MAVLink_local_position_ned_message(t, 3.3 * k, 4.4 * k, 0, 1.5, 2.0, 0),
            mav.MAVLink_wind_message(200.0, 5.0, 0.0),
            mav.MAVLink_named_value_float_message(t, b"AppWndSpd", 6.5),
            mav.MAVLink_named_value_float_message(t, b"AppWndDir", -40.0),
            mav.MAVLink_named_value_float_message(t, b"LOCKSTEP", t / 1000),
        ]
    msgs += [
        mav.MAVLink_home_position_message(360664000, 1203700000, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
        mav.MAVLink_servo_output_raw_message(1300, 0, 1600, 1500, 1500, 1300, 0, 0, 0, 0),
        mav.MAVLink_command_ack_message(183, 4, 0, 0, 1, 191),
        mav.MAVLink_statustext_message(4, b"PreArm: fuzz seed"),
    ]
    return frames(v, msgs)


def signing_sessions():
    """SETUP_SIGNING (unsigned), then messages signed with that key and some unsigned."""
    key = hashlib.sha256(b"SECRET").digest()
    g = link(255, 190)
    setup = frames(g, [mav.MAVLink_setup_signing_message(1, 1, key, 300_000_000_000)])
    signed = frames(
        link(255, 190, key),
        [
            mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
            mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.MAVLink_setup_signing_message(1, 1, bytes(32), 0),
        ],
    )
    plain = frames(g, [mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)])
    return setup + signed + plain


def servo_packet(rate, count, rudder, sail):
    """ArduPilot's 40-byte JSON-backend servo packet: magic, frame rate, frame count, 16 pulses."""
    pwm = [0] * 16
    pwm[0], pwm[3] = rudder, sail
    return struct.pack("<HHI16H", 18458, rate, count, *pwm)


def json_packet_seeds():
    """The JSON physics' two input forms (fuzz/fuzz_targets/json_packet.rs): raw datagrams
    with a length byte each, and records [op] [the packet after its magic]."""
    d = os.path.join(HERE, "corpus", "json_packet")
    os.makedirs(d, exist_ok=True)
    raw = bytearray([0x00])
    for dgram in [servo_packet(200, 0, 1500, 1000), servo_packet(200, 1, 1800, 1300),
                  servo_packet(200, 1, 1800, 1300), b"junk!", servo_packet(200, 0, 1500, 1000)[:39],
                  servo_packet(1200, 2, 1200, 2000), servo_packet(200, 0, 1500, 1000)]:
        raw += bytes([len(dgram)]) + dgram
    with open(os.path.join(d, "seed-frames-raw"), "wb") as fh:
        fh.write(bytes(raw))
    rec = bytearray([0x01])
    frames = [(0, 200, k, 1500 + 20 * k, 1000 + 40 * k) for k in range(12)]
    frames[5] = (1, 200, 5, 1600, 1200)  # released before frame 5
    frames += [(0, 1, 12, 2000, 2000), (0, 1, 12, 2000, 2000), (2, 200, 13, 1500, 1500),
               (4 | (20 << 3), 200, 13, 1500, 1500), (0, 200, 0, 1500, 1000)]
    for op, rate, count, rudder, sail in frames:
        rec += bytes([op]) + servo_packet(rate, count, rudder, sail)[2:]
    with open(os.path.join(d, "seed-frames-records"), "wb") as fh:
        fh.write(bytes(rec))


if __name__ == "__main__":
    write("gcs_inbound", "session", gcs_session(), GCS_IDS)
    write("gcs_inbound", "controllers", gcs_controllers(), GCS_IDS)
    write("vehicle_inbound", "telemetry", vehicle_session(), VEHICLE_IDS)
    # Records carry no signature, so the signing seeds are raw only.
    write("signing", "setup", signing_sessions(), None)
    write("signing", "gcs", gcs_session(), GCS_IDS)
    json_packet_seeds()
