"""ArduPilot Rover's real SITL firmware as a sailboat flight controller, for testing what sailmpc
sends it (ardupilot/scripts/sailmpc_servo.lua) against ArduPilot itself.

`FC` starts `bin/ardurover --model sailboat` of the firmware folder (`SAILMPC_ARDUPILOT`, else
`REPO/../shared/ardupilot`, see its README.md) in a temporary working directory of its own, with
`scripts/` holding the project's script (it needs no MAVLink Lua modules), on a free instance
number (`-I N`, ports 5760+10N..), with `--defaults rover.parm,sailboat.parm,
ardupilot/sailmpc.parm`. It connects the ground station on SERIAL0 first (the firmware waits for
that connection before it runs; source system 255) and offers a companion link on SERIAL1
(source system 1, component 191). Each link has a reader thread that keeps every message with
its arrival index, so a test waits for "the next X after this point" without missing any.

Every wait is bounded; the process is killed at teardown, and with the test process
(PR_SET_PDEATHSIG). A missing firmware folder is a test failure, not a skip: CI has it.

The same class runs the firmware on sailmpc's own physics instead (`FC(model="JSON:127.0.0.1",
defaults=[FUJIN_PARM], script=False, instance=N)`, ArduPilot's JSON backend), beside a
`JsonPhysics` (`sailmpc physics --json` on 127.0.0.1:9002+10N, its track in a CSV file), and
`FC.restart()` kills and starts the firmware again on the same instance and folder.

The firmware runs at `SPEEDUP` times real time (wall-clock based). Its timeouts (the script's
hold times, ArduPilot's protocol timeouts) run on its own clock, so the tests measure on
SERVO_OUTPUT_RAW.time_usec, not wall time. Few streams are asked for: a pymavlink client that
asks for every stream at a speed-up falls behind (see the firmware's README).
"""

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
REPO = Path(__file__).resolve().parents[2]
ARDUPILOT = Path(os.environ.get("SAILMPC_ARDUPILOT", REPO.parent / "shared" / "ardupilot"))
SCRIPT = REPO / "ardupilot" / "scripts" / "sailmpc_servo.lua"
PARM = REPO / "ardupilot" / "sailmpc.parm"
FUJIN_PARM = REPO / "ardupilot" / "fujin.parm"
BIN = Path(os.environ.get("SAILMPC_BIN", REPO / "target" / "release" / "sailmpc"))

SPEEDUP = 5
HOME = (36.0664, 120.37, 0, 0)

# Rover/mode.h
MANUAL, HOLD, AUTO = 0, 4, 10

# A reach east then a run south from HOME, for engage() (AUTO needs a mission).
MISSION = [(36.0700, 120.3700), (36.0700, 120.3760), (36.0664, 120.3760)]

FC_SYSID, FC_COMPID = 1, 1
GCS_SYSID, GCS_COMPID = 255, 190
COMPANION_SYSID, COMPANION_COMPID = 1, 191


def _die_with_parent():
    """In the child before exec: SIGKILL it when the test process dies (Linux)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _port_free(port, kind):
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance():
    """An instance number N whose ports (TCP 5760..5763 + 10N, UDP 5501..5503 + 10N, the
    simulator's) are free now. Starts from a pid-dependent N so parallel runs rarely meet."""
    start = 20 + os.getpid() % 40
    for k in range(60):
        n = 20 + (start - 20 + k) % 60
        tcp = [5760 + 10 * n + i for i in range(4)]
        udp = [5501 + 10 * n + i for i in range(3)] + [9002 + 10 * n, 9003 + 10 * n]
        if all(_port_free(p, socket.SOCK_STREAM) for p in tcp) and all(
            _port_free(p, socket.SOCK_DGRAM) for p in udp
        ):
            return n
    raise RuntimeError("no free ArduPilot SITL instance number in 20..79")


class Link:
    """A pymavlink TCP connection to one of the firmware's serial ports, read by a thread that
    stores every message (in `self.msgs`, in arrival order; `mark()` is the current end)."""

    def __init__(self, port, source_system, source_component, timeout=20.0, url=None):
        """`url`: a pymavlink connection string instead of TCP to `port` (the emulator's links
        are UDP: `udpout:127.0.0.1:PORT`)."""
        url = url or f"tcp:127.0.0.1:{port}"
        deadline = time.monotonic() + timeout
        last_err = None
        self.conn = None
        while time.monotonic() < deadline:
            try:
                self.conn = mavutil.mavlink_connection(
                    url, source_system=source_system,
                    source_component=source_component, autoreconnect=False, retries=0,
                )
                break
            except Exception as e:  # connection refused while the firmware starts
                last_err = e
                time.sleep(0.2)
        if self.conn is None:
            raise AssertionError(f"could not connect to {url} in {timeout} s: {last_err}")
        self.port = port
        self.msgs = []
        self.last = {}  # type -> the latest message of that type
        self.cv = threading.Condition()
        self.closed = False
        self.lock = threading.Lock()  # serialises sends (heartbeat thread vs test)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while not self.closed:
            try:
                m = self.conn.recv_msg()
            except Exception:
                if self.closed:
                    return
                time.sleep(0.01)
                continue
            if m is None:
                time.sleep(0.002)
                continue
            if m.get_type() == "BAD_DATA":
                continue
            with self.cv:
                m._wall = time.monotonic()
                self.msgs.append(m)
                self.last[m.get_type()] = m
                self.cv.notify_all()

    def send(self, fn, *args):
        with self.lock:
            getattr(self.conn.mav, fn)(*args)

    def mark(self):
        with self.cv:
            return len(self.msgs)

    def since(self, start, types=None):
        with self.cv:
            ms = self.msgs[start:]
        if types is None:
            return ms
        types = {types} if isinstance(types, str) else set(types)
        return [m for m in ms if m.get_type() in types]

    def wait(self, types, timeout, cond=None, start=None, what=None, fail=True):
        """The first message of `types` at index >= `start` (default: from now) for which `cond`
        holds. Returns (message, its index); (None, None) or AssertionError after `timeout`."""
        types = {types} if isinstance(types, str) else set(types)
        i = self.mark() if start is None else start
        deadline = time.monotonic() + timeout
        with self.cv:
            while True:
                while i < len(self.msgs):
                    m = self.msgs[i]
                    i += 1
                    if m.get_type() in types and (cond is None or cond(m)):
                        return m, i - 1
                left = deadline - time.monotonic()
                if left <= 0:
                    if fail:
                        raise AssertionError(f"no {what or '/'.join(sorted(types))} within {timeout} s (wall)")
                    return None, None
                self.cv.wait(min(left, 0.2))

    def texts(self, start=None):
        return [m.text for m in self.since(start or 0, "STATUSTEXT")]

    def close(self):
        self.closed = True
        try:
            self.conn.close()
        except Exception:
            pass
        self.thread.join(timeout=2)


class FcHelpers:
    """What a test asks of either flight controller (ArduPilot's SITL here, the emulator in
    emulator_fc.py) over its `gcs` and `companion` links: one implementation for both."""

    def _heartbeats(self):
        while not self._hb_stop.wait(0.5):
            for link in list(self.links):
                if link is self.gcs:
                    typ = M.MAV_TYPE_GCS
                else:
                    typ = M.MAV_TYPE_ONBOARD_CONTROLLER
                try:
                    link.send("heartbeat_send", typ, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                except Exception:
                    pass

    servo_hz = 20

    def _connect_links(self, connect_companion, gcs_what, companion_what):
        """The ground station's link (its HEARTBEAT thread, no streams but SERVO_OUTPUT_RAW at
        `servo_hz` (20) of the FC's clock: the outputs and the FC's time), then, when asked, a pymavlink
        stand-in for the companion (without it the companion port is left for a real
        `sailmpc companion --behind-fc`)."""
        self.gcs = self._link(self.gcs_port, GCS_SYSID, GCS_COMPID)
        self._hb_thread = threading.Thread(target=self._heartbeats, daemon=True)
        self._hb_thread.start()
        self.gcs.wait("HEARTBEAT", 20, lambda m: m.get_srcComponent() == FC_COMPID, what=gcs_what)
        self._quiet_streams(self.gcs)
        self.set_interval(self.gcs, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, self.servo_hz)
        self.gcs.wait("SERVO_OUTPUT_RAW", 10, what="SERVO_OUTPUT_RAW after SET_MESSAGE_INTERVAL")
        if connect_companion:
            self.companion = self._link(self.companion_port, COMPANION_SYSID, COMPANION_COMPID)
            self.companion.wait("HEARTBEAT", 20, lambda m: m.get_srcComponent() == FC_COMPID,
                                what=companion_what)
            self._quiet_streams(self.companion)

    def _quiet_streams(self, link):
        """No periodic streams but what a test asks for (HEARTBEAT always comes)."""
        link.send("request_data_stream_send", FC_SYSID, FC_COMPID, M.MAV_DATA_STREAM_ALL, 0, 0)

    def command(self, link, cmd, *params, timeout=5.0):
        """COMMAND_LONG `cmd` on `link` to the FC; returns the COMMAND_ACK."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        start = link.mark()
        link.send("command_long_send", FC_SYSID, FC_COMPID, cmd, 0, *p)
        ack, _ = link.wait("COMMAND_ACK", timeout, lambda a: a.command == cmd, start=start,
                           what=f"COMMAND_ACK for command {cmd}")
        return ack

    def set_interval(self, link, msgid, hz):
        ack = self.command(link, M.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)
        assert ack.result == M.MAV_RESULT_ACCEPTED, f"SET_MESSAGE_INTERVAL {msgid}: result {ack.result}"

    def fc_time_us(self):
        """The FC's clock as of the latest SERVO_OUTPUT_RAW received (us since boot)."""
        m = self.gcs.last.get("SERVO_OUTPUT_RAW")
        assert m is not None, "no SERVO_OUTPUT_RAW received yet"
        return m.time_usec

    def servo(self, timeout=5.0, start=None, cond=None):
        """The next SERVO_OUTPUT_RAW on the ground station link."""
        m, _ = self.gcs.wait("SERVO_OUTPUT_RAW", timeout, cond, start=start)
        return m

    def heartbeat(self, timeout=5.0):
        m, _ = self.gcs.wait("HEARTBEAT", timeout, lambda h: h.get_srcComponent() == FC_COMPID)
        return m

    def mode(self):
        return self.heartbeat().custom_mode

    def armed(self):
        return bool(self.heartbeat().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def user_1(self, rudder, sail, hold_ms=0):
        """One MAV_CMD_USER_1 from the companion (no wait)."""
        self.companion.send("command_long_send", FC_SYSID, FC_COMPID, 31010, 0,
                            float(rudder), float(sail), float(hold_ms), 0, 0, 0, 0)


    # -- flight controller states, as the conformance tests name them: the same commands for
    #    ArduPilot and the emulator ----------------------------------------------------------

    def set_mode(self, mode, timeout=15.0):
        """MAV_CMD_DO_SET_MODE from the ground station until a HEARTBEAT shows `mode`."""
        deadline = time.monotonic() + timeout
        last = None
        while time.monotonic() < deadline:
            ack = self.command(self.gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            last = ack.result
            if ack.result == M.MAV_RESULT_ACCEPTED:
                hb, _ = self.gcs.wait("HEARTBEAT", 5, lambda h: h.get_srcComponent() == FC_COMPID
                                      and h.custom_mode == mode, fail=False)
                if hb is not None:
                    return
            time.sleep(0.3)
        raise AssertionError(f"mode {mode} not taken in {timeout} s (last ACK result {last}); "
                             f"STATUSTEXTs: {self.gcs.texts()[-8:]}")

    def wait_armable_and_arm(self, timeout=60.0):
        """Arms from the ground station, retrying while ArduPilot refuses (EKF/GPS not ready:
        "Arm: System not initialised", ...), bounded. Returns the wall seconds it took. An arm
        accepted and then at once undone ("Throttle disarmed" before an armed HEARTBEAT: seen on
        the JSON backend at high speed-ups, cause unknown) is tried again at once and counted
        in `self.undone_arms`."""
        t0 = time.monotonic()
        deadline = t0 + timeout
        last = None
        self.undone_arms = 0

        def armed_or_undone(m):
            if m.get_type() == "STATUSTEXT":
                return m.text == "Throttle disarmed"
            return m.get_srcComponent() == FC_COMPID and m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED

        while time.monotonic() < deadline:
            self.check_alive()
            start = self.gcs.mark()
            ack = self.command(self.gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            last = ack.result
            if ack.result == M.MAV_RESULT_ACCEPTED:
                m, _ = self.gcs.wait(["HEARTBEAT", "STATUSTEXT"], 5, armed_or_undone, fail=False)
                if m is not None and m.get_type() == "HEARTBEAT":
                    return time.monotonic() - t0
                if m is not None:
                    self.undone_arms += 1
                    continue
            self.gcs.wait("STATUSTEXT", 1.0, start=start, fail=False)
            time.sleep(0.5)
        raise AssertionError(f"not armed within {timeout} s (last ACK result {last}); "
                             f"STATUSTEXTs: {self.gcs.texts()[-8:]}")

    def disarm(self):
        ack = self.command(self.gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # forced
        assert ack.result == M.MAV_RESULT_ACCEPTED, f"disarm: result {ack.result}"
        self.gcs.wait("HEARTBEAT", 5, lambda h: h.get_srcComponent() == FC_COMPID
                      and not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, what="disarmed HEARTBEAT")

    def upload_mission(self, waypoints, timeout=20.0):
        """Uploads home + `waypoints` [(lat, lon), ...] from the ground station: MISSION_COUNT,
        then each MISSION_REQUEST (ArduPilot asks with MISSION_REQUEST, not _INT) answered with
        MISSION_ITEM_INT. Returns the MISSION_ACK type."""
        items = [(HOME[0], HOME[1], M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL)]
        items += [(lat, lon, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) for lat, lon in waypoints]
        link = self.gcs
        start = link.mark()
        link.send("mission_count_send", FC_SYSID, FC_COMPID, len(items), M.MAV_MISSION_TYPE_MISSION)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m, idx = link.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], 5.0, start=start,
                               what="MISSION_REQUEST or MISSION_ACK")
            start = idx + 1
            if m.get_type() == "MISSION_ACK":
                return m.type
            lat, lon, cmd, frame = items[m.seq]
            link.send("mission_item_int_send", FC_SYSID, FC_COMPID, m.seq, frame, cmd, 0, 1,
                      0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0,
                      M.MAV_MISSION_TYPE_MISSION)
        raise AssertionError(f"mission upload did not finish in {timeout} s")

    def arm_if_disarmed(self):
        if not self.armed():
            took = self.wait_armable_and_arm()
            print(f"armed after {took:.1f} s wall of retries")

    def engage(self, mission=MISSION):
        """Where the companion may steer: armed in AUTO with a mission (uploaded once)."""
        self.arm_if_disarmed()
        if self.mode() != AUTO:
            if not getattr(self, "_mission_uploaded", False):
                result = self.upload_mission(mission)
                assert result == M.MAV_MISSION_ACCEPTED, f"mission upload: MISSION_ACK type {result}"
                self._mission_uploaded = True
            self.set_mode(AUTO)

    def disengage(self, state):
        """Where the companion may not steer: "disarmed" or "armed in HOLD"."""
        if state == "disarmed":
            if self.armed():
                self.disarm()
        elif state == "armed in HOLD":
            self.arm_if_disarmed()
            if self.mode() != HOLD:
                self.set_mode(HOLD)
        else:
            raise ValueError(f"unknown state {state!r}")

    def pilot_steers(self):
        """Where RC input (RC_CHANNELS_OVERRIDE from SYSID_MYGCS) moves the outputs: armed in
        MANUAL (in the other modes RC input is the pilot's, not the outputs')."""
        self.arm_if_disarmed()
        if self.mode() != MANUAL:
            self.set_mode(MANUAL)


class FC(FcHelpers):
    """One running ArduPilot Rover SITL: by default ArduPilot's own sailboat with the sailmpc
    script installed; `model`, `defaults`, `script` and `instance` put it on another physics
    (the JSON backend) with other defaults files."""

    def __init__(self, speedup=SPEEDUP, extra_defaults=(), connect_companion=True, model="sailboat",
                 defaults=None, script=True, instance=None, servo_hz=20, home=HOME):
        if not (ARDUPILOT / "bin" / "ardurover").exists():
            pytest.fail(
                f"ArduPilot SITL firmware not found: {ARDUPILOT}/bin/ardurover missing "
                "(CI has it at ../shared/ardupilot; set SAILMPC_ARDUPILOT to its folder)",
                pytrace=False,
            )
        self.speedup = speedup
        self.servo_hz = servo_hz
        self.connect_companion = connect_companion
        self.dir = Path(tempfile.mkdtemp(prefix="sailmpc-ardupilot-"))
        if script:
            scripts = self.dir / "scripts"
            scripts.mkdir()
            shutil.copy(SCRIPT, scripts / SCRIPT.name)
        if defaults is None:
            defaults = [ARDUPILOT / "params" / "rover.parm", ARDUPILOT / "params" / "sailboat.parm", PARM]
        defaults = list(defaults) + [Path(p) for p in extra_defaults]
        self.instance = free_instance() if instance is None else instance
        self.gcs_port = 5760 + 10 * self.instance
        self.companion_port = 5762 + 10 * self.instance
        self.args = [
            str(ARDUPILOT / "bin" / "ardurover"), "--model", model, "--speedup", str(speedup),
            "-w", "-I", str(self.instance), "--defaults", ",".join(str(d) for d in defaults),
            "--home", ",".join(str(x) for x in home),
        ]
        self.log = open(self.dir / "ardurover.log", "w")
        self.links = []
        self._hb_stop = threading.Event()
        self._start()

    def _start(self):
        """Starts the firmware (line-buffered stdout, so its log is live) and connects."""
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            ["stdbuf", "-o0"] + self.args, cwd=self.dir, stdout=self.log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self.gcs = None
        self.companion = None
        try:
            self._connect_links(self.connect_companion, "HEARTBEAT from the FC on SERIAL0",
                                "HEARTBEAT from the FC on SERIAL1")
        except BaseException:
            self.stop()
            raise

    def restart(self):
        """Kills the firmware and starts it again: same instance, folder and arguments (`-w`:
        its parameters from the defaults again)."""
        self._close_links()
        self.proc.kill()
        self.proc.wait(timeout=10)
        self._hb_stop = threading.Event()
        self._start()

    # -- process and links ------------------------------------------------------------------

    def _link(self, port, sysid, compid):
        self.check_alive()
        link = Link(port, sysid, compid)
        self.links.append(link)
        return link

    def check_alive(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"ardurover exited with {self.proc.returncode}: {self.log_text()}")

    def log_text(self):
        if not self.log.closed:
            self.log.flush()
        return (self.dir / "ardurover.log").read_text(errors="replace")[-2000:]

    def _close_links(self):
        self._hb_stop.set()
        for link in self.links:
            link.close()
        self.links = []

    def stop(self):
        self._close_links()
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    kind = "ardupilot"

    def variant(self, wind_speed_sensor=True):
        """A second, fresh FC like this one but for the wind speed sensor (WNDVN_SPEED_TYPE 0
        when False: WIND's speed is then 0)."""
        extra = []
        if not wind_speed_sensor:
            extra.append(self.dir / "no_wind_speed_sensor.parm")
            extra[0].write_text("WNDVN_SPEED_TYPE 0\n")
        return FC(speedup=self.speedup, extra_defaults=extra)


class JsonPhysics:
    """`sailmpc physics --json 127.0.0.1:PORT` (PORT = 9002 + 10 * instance, where ArduPilot's
    `-I instance` sends), writing its track to `track` every `track_every` s of physics time;
    stdout and stderr kept in `lines` by a reader thread each. `release()` writes the line on
    its standard input that releases the held boat; `stop()` ends it with SIGINT (its Ctrl-C,
    which prints the counters) and returns its output."""

    def __init__(self, instance, track, extra=(), track_every=0.05):
        if not BIN.exists():
            pytest.fail(f"{BIN} not built: run `cargo build --release` first", pytrace=False)
        self.port = 9002 + 10 * instance
        self.track = Path(track)
        args = [str(BIN), "physics", "--json", f"127.0.0.1:{self.port}", "--track", str(self.track),
                "--track-every", str(track_every), *extra]
        self.lines = []
        self.cv = threading.Condition()
        self.proc = subprocess.Popen(
            args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.PIPE,
            text=True, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self.readers = [threading.Thread(target=self._read, args=(f,), daemon=True)
                        for f in (self.proc.stdout, self.proc.stderr)]
        for r in self.readers:
            r.start()
        self.wait_line(lambda l: f" on 127.0.0.1:{self.port} " in l, 10, "the bound address")

    def _read(self, f):
        for line in f:
            with self.cv:
                self.lines.append(line.rstrip("\n"))
                self.cv.notify_all()

    def wait_line(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        with self.cv:
            while True:
                hit = next((l for l in self.lines if cond(l)), None)
                if hit is not None:
                    return hit
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise AssertionError(f"no line with {what} from sailmpc physics in {timeout} s "
                                         f"(exit {self.proc.poll()}): {self.lines[-10:]}")
                self.cv.wait(min(left, 0.2))

    def release(self):
        self.proc.stdin.write("release\n")
        self.proc.stdin.flush()

    def rows(self):
        """The track so far: a dict of floats (and the phase) per row."""
        import csv
        with open(self.track, newline="") as f:
            return [{k: (v if k == "phase" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]

    def stop(self):
        import signal
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        for r in self.readers:
            r.join(timeout=2)
        return list(self.lines)


@pytest.fixture(scope="module")
def ardupilot_fc():
    """A running ArduPilot Rover SITL sailboat with sailmpc_servo.lua (module scope: booting and
    arming take seconds; the tests of a module share it, each setting the state it needs)."""
    fc = FC()
    try:
        yield fc
    finally:
        fc.stop()
