"""MAVLink 2 signing with pymavlink's own implementation: a sim started with
`--signing-passphrase secret` obeys a client that called `setup_signing(sha256(b"secret"))`
(and that client, which now refuses anything unsigned or badly signed, hears the vehicle: its
telemetry is signed with the same key), while a client that does not sign, or signs with
another key, is ignored."""

import hashlib
import time

from pymavlink import mavutil

from conftest import command, expect, gcs_heartbeat, recv

M = mavutil.mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def connect(sim, sysid, timeout=20.0):
    """A client of its own system id (so that ACKs go to it alone), heard by the vehicle."""
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{sim.port}", source_system=sysid, source_component=190
    )
    sim.conns.append(conn)
    deadline = time.monotonic() + timeout
    # The flight controller's HEARTBEAT (1/1), not the companion's that it routes (1/191).
    while True:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcComponent() == 1:
            break
        assert time.monotonic() < deadline, f"no HEARTBEAT from the sim: {sim.log_text()}"
        gcs_heartbeat(conn)
    conn.target_system, conn.target_component = 1, 1
    return conn


def drain(conn):
    """Reads what queued up while the test talked to another client: a full socket buffer
    would drop the reply the next command waits for."""
    while conn.recv_match(blocking=False) is not None:
        pass


def armed(conn):
    hb = expect(conn, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def ignored(conn, cmd, *params):
    """Sends COMMAND_LONG `cmd`; True if no COMMAND_ACK for it came within 2 s."""
    p = list(params) + [0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(conn, "COMMAND_ACK", 2.0, lambda a: a.command == cmd) is None


def test_signed_client_is_obeyed_unsigned_and_wrong_key_are_not(start_sim):
    sim = start_sim(extra=("--signing-passphrase", "secret"))
    # An unsigned HEARTBEAT is enough to be heard, so every client connects the usual way.
    signed = connect(sim, 255)
    signed.setup_signing(hashlib.sha256(b"secret").digest(), sign_outgoing=True)
    plain = connect(sim, 254)
    wrong = connect(sim, 253)
    wrong.setup_signing(hashlib.sha256(b"guess").digest(), sign_outgoing=True)
    # The wrongly keyed client rejects the vehicle's telemetry itself (pymavlink checks it with
    # its own key), so its ARM's fate is read from the vehicle's HEARTBEAT below.
    wrong.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert wrong.mav.signing.goodsig_count == 0
    drain(plain)
    assert ignored(plain, ARM, 1), "unsigned ARM answered"
    assert not armed(plain), "armed by an unsigned or wrongly signed client"

    # pymavlink checks the vehicle's signatures itself: an ACK reaching `signed` is signed.
    drain(signed)
    gcs_heartbeat(signed)
    assert command(signed, ARM, 1) == M.MAV_RESULT_ACCEPTED
    assert armed(signed)
    assert signed.mav.signing.goodsig_count > 0
    assert signed.mav.signing.badsig_count == 0
    assert command(signed, ARM, 0) == M.MAV_RESULT_ACCEPTED
    assert not armed(signed)
    # The unsigned client still hears the (signed) telemetry; its commands stay ignored.
    drain(plain)
    assert ignored(plain, ARM, 1), "unsigned ARM answered after a signed session"
    assert not armed(signed)
