"""Shared fixtures and helpers for the pymavlink tests: each test starts its own `sailmpc sim`
on a free loopback port (`--gcs udpin:127.0.0.1:PORT`), with a temporary output and state
folder, and kills it at teardown.

The binary is `$SAILMPC_BIN`, or `target/release/sailmpc` of this checkout (what
`cargo test --release` builds). Every wait is bounded; nothing leaves 127.0.0.1.

The sims run with `--speedup N`, not `--lockstep`: armed, lockstep runs at hundreds to
thousands of times real time and streams telemetry on simulated time, up to about 30 000
messages per wall second, more than a Python client parses, so the kernel drops datagrams
(about one in eight measured at full speed), replies included. At 10-50x the streams are a
few hundred messages a second and nothing is lost, while a 400 s mission still takes seconds.
"""

import itertools
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

# The sim speaks MAVLink 2 only; pymavlink picks its wire version from this variable when
# mavutil is first imported (a user script does the same).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil, mavwp  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("SAILMPC_BIN", REPO / "target" / "release" / "sailmpc"))
WAYPOINTS = REPO / "scenarios" / "four_point.waypoints"

# Home of scenarios/four_point.toml.
HOME_LAT, HOME_LON = 36.0664, 120.37


def free_udp_port():
    """A UDP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent():
    """In the child before exec: on Linux, ask for SIGKILL when the test process dies, so a
    killed pytest run leaves no sim behind (teardown kills it in the normal case)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def gcs_heartbeat(conn):
    conn.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )


def roomy_receive_buffer(conn):
    """A 4 MB receive buffer on a pymavlink UDP connection: at a speed-up the boat sends
    hundreds of messages a second (its own and the companion's, routed through it), and a
    Python reader on a busy machine falls behind; loopback UDP then drops what a test waits
    for. The kernel caps it at net.core.rmem_max."""
    conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)


class Sim:
    """One `sailmpc sim` process with the GCS link listening on a free UDP port, which the sim
    picks itself (`udpin:127.0.0.1:0`) and names on its stdout: a port chosen here and bound
    later could be taken in between, by the sim's own companion port among others."""

    _count = itertools.count()

    def __init__(self, tmp: Path, *, state_dir=None, extra=(), speedup=10):
        if not BIN.exists():
            raise RuntimeError(f"{BIN} not built: run `cargo build --release` first")
        n = next(Sim._count)
        self.out = tmp / f"out-{n}"
        self.state_dir = Path(state_dir) if state_dir else tmp / "state"
        args = [str(BIN), "sim", "--quiet", "--no-noise"]
        args += ["--speedup", str(speedup)]
        args += [
            "--gcs", "udpin:127.0.0.1:0",
            "--out", str(self.out),
            "--state-dir", str(self.state_dir),
            *extra,
        ]
        self.log = open(tmp / f"sim-{n}.log", "w")
        self.proc = subprocess.Popen(
            args, cwd=REPO, stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self.conns = []
        self.port = self._gcs_port(timeout=20.0)

    def _gcs_port(self, timeout):
        """The port of the sim's `sailmpc: GCS link on 127.0.0.1:PORT` line."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = re.search(r"^sailmpc: GCS link on 127\.0\.0\.1:(\d+)\b",
                          Path(self.log.name).read_text(), re.M)
            if m:
                return int(m.group(1))
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.stop()
        raise AssertionError(f"no `sailmpc: GCS link on ...` line from the sim in {timeout} s: "
                             f"{Path(self.log.name).read_text()[-2000:]}")

    def connect(self, timeout=20.0):
        """A pymavlink connection that the sim has accepted as a peer (a HEARTBEAT came back)."""
        conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=255, source_component=190
        )
        roomy_receive_buffer(conn)
        self.conns.append(conn)
        deadline = time.monotonic() + timeout
        while True:
            assert self.proc.poll() is None, f"sim exited with {self.proc.returncode}: {self.log_text()}"
            assert time.monotonic() < deadline, f"no HEARTBEAT from the sim: {self.log_text()}"
            gcs_heartbeat(conn)
            # The flight controller's (1/1): the companion's HEARTBEAT (1/191, an onboard
            # controller) comes through it too, and pymavlink takes its vehicle type and mode
            # table only from an autopilot's.
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcComponent() == 1:
                break
        # Address our messages to the vehicle that answered.
        conn.target_system, conn.target_component = 1, 1
        return conn

    def log_text(self):
        if not self.log.closed:
            self.log.flush()
        return Path(self.log.name).read_text()[-2000:]

    def stop(self):
        for c in self.conns:
            c.close()
        self.conns = []
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self.log.close()


@pytest.fixture
def start_sim(tmp_path):
    """Factory: `start_sim(state_dir=None, extra=(), speedup=10)` -> a running Sim.
    Every sim started is killed at teardown."""
    sims = []

    def start(**kw):
        s = Sim(tmp_path, **kw)
        sims.append(s)
        return s

    yield start
    for s in sims:
        s.stop()


@pytest.fixture
def sim(start_sim):
    """A sim at 10x with a fresh state folder and a connected pymavlink client: (sim, conn)."""
    s = start_sim()
    return s, s.connect()


# ------------------------------------------------------------------------------------------
# Helpers a GCS script would write
# ------------------------------------------------------------------------------------------


def recv(conn, types, timeout, cond=None):
    """The next message of `types` (a name or list) for which `cond` holds, or None after
    `timeout` s. Keeps the link alive with a heartbeat every second while waiting."""
    deadline = time.monotonic() + timeout
    next_hb = time.monotonic() + 1.0
    while True:
        now = time.monotonic()
        if now >= deadline:
            return None
        if now >= next_hb:
            gcs_heartbeat(conn)
            next_hb = now + 1.0
        m = conn.recv_match(type=types, blocking=True, timeout=min(0.5, deadline - now))
        if m is not None and (cond is None or cond(m)):
            return m


def expect(conn, types, timeout, cond=None, what=None):
    m = recv(conn, types, timeout, cond)
    assert m is not None, f"no {what or types} within {timeout} s"
    return m


def command(conn, cmd, *params, timeout=5.0):
    """COMMAND_LONG `cmd` with up to 7 params; returns the COMMAND_ACK's result."""
    p = list(params) + [0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = expect(conn, "COMMAND_ACK", timeout, lambda a: a.command == cmd, f"COMMAND_ACK for {cmd}")
    return ack.result


def wp_items(filename):
    """The MISSION_ITEM_INTs of a QGC WPL 110 file read with mavwp (lat/lon in degE7)."""
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    loader.load(str(filename))
    items = []
    for i in range(loader.count()):
        w = loader.wp(i)
        items.append(
            dict(
                seq=w.seq, frame=w.frame, command=w.command, current=w.current,
                autocontinue=w.autocontinue, param1=w.param1, param2=w.param2,
                param3=w.param3, param4=w.param4,
                x=int(round(w.x * 1e7)), y=int(round(w.y * 1e7)), z=w.z,
            )
        )
    return items


def send_item(conn, it):
    conn.mav.mission_item_int_send(
        1, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
        it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
        mavutil.mavlink.MAV_MISSION_TYPE_MISSION,
    )


def upload(conn, items, answer=None, timeout=30.0):
    """Uploads `items`: MISSION_COUNT, then answers each MISSION_REQUEST_INT with
    `answer(seq, nth_request)` (default: the item asked for; return None to drop the request).
    Returns (MISSION_ACK type, list of requested seqs in order)."""
    conn.mav.mission_count_send(1, 1, len(items), mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    requested = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5.0)
        assert m is not None, f"upload stalled after requests {requested}"
        if m.get_type() == "MISSION_ACK":
            return m.type, requested
        requested.append(m.seq)
        item = answer(m.seq, len(requested) - 1) if answer else items[m.seq]
        if item is not None:
            send_item(conn, item)
    raise AssertionError(f"upload did not finish in {timeout} s; requests {requested}")


def download(conn, timeout=10.0):
    """The vehicle's mission as a list of MISSION_ITEM_INT messages (a final ACK is sent)."""
    conn.mav.mission_request_list_send(1, 1, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    count = expect(conn, "MISSION_COUNT", timeout).count
    items = []
    for seq in range(count):
        conn.mav.mission_request_int_send(1, 1, seq, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
        items.append(
            expect(conn, "MISSION_ITEM_INT", timeout, lambda m, s=seq: m.seq == s, f"item {seq}")
        )
    conn.mav.mission_ack_send(
        1, 1, mavutil.mavlink.MAV_MISSION_ACCEPTED, mavutil.mavlink.MAV_MISSION_TYPE_MISSION
    )
    return items


def cli_param_names():
    """The parameter names of `sailmpc sim`'s flight controller (what a ground station lists
    from component 1), as `sailmpc params list --flight-controller` prints them, in its order."""
    out = subprocess.run(
        [str(BIN), "params", "list", "--flight-controller"], cwd=REPO, capture_output=True, text=True, timeout=30, check=True
    ).stdout.splitlines()
    assert out[0].split()[0] == "name", out[0]
    return [line.split()[0] for line in out[1:] if line.strip()]


def distance_m(lat1, lon1, lat2, lon2):
    """Flat-earth distance in m between two nearby points given in degrees."""
    r = 6371000.0
    dn = math.radians(lat2 - lat1) * r
    de = math.radians(lon2 - lon1) * r * math.cos(math.radians((lat1 + lat2) / 2))
    return math.hypot(dn, de)


# The ArduPilot SITL flight controller (tests/pymavlink/ardupilot_fc.py): its fixture, registered
# here so any test module can ask for it.
from ardupilot_fc import ardupilot_fc  # noqa: E402,F401
