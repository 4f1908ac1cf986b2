"""`sailmpc companion --behind-fc` beside a flight controller, the topology of a real boat, on
both flight controllers the project knows: ArduPilot Rover's real SITL firmware (the companion on
its SERIAL1, TCP) and `sailmpc sim --no-companion`'s flight controller (the companion on its
companion port, UDP). The ground station (system 255) uploads the mission to the flight
controller, arms it and picks AUTO; the companion (system 1, component 191) reads the mission,
the mode and MISSION_CURRENT from it, and its rudder and sail reach the outputs through the servo
contract (ardupilot/scripts/sailmpc_servo.lua on ArduPilot). Times are the FC's
(SERVO_OUTPUT_RAW.time_usec): both run at a speed-up, not in lockstep.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from ardupilot_fc import AUTO, FC, HOLD
from emulator_fc import EmulatorFC

M = mavutil.mavlink
REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("SAILMPC_BIN", REPO / "target" / "release" / "sailmpc"))
BOAT = REPO / "boats" / "ardupilot_sailboat.toml"
COMPANION = 191
# A reach east then a run south, about 400 m and 330 m, in the SITL's 3 m/s wind from the south
# (SIM_WIND_DIR 180).
MISSION = [(36.0700, 120.3700), (36.0700, 120.3760), (36.0664, 120.3760)]


def _die_with_parent():
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Companion:
    """One `sailmpc companion --behind-fc` on the FC's SERIAL1."""

    def __init__(self, fc, tmp, *extra):
        assert BIN.exists(), f"{BIN} not built: run `cargo build --release` first"
        # On ArduPilot the boat is SIM_Sailboat's (boats/ardupilot_sailboat.toml); the emulator
        # sails the companion's own default boat.
        boat = ["--boat", str(BOAT)] if fc.kind == "ardupilot" else []
        if fc.kind == "ardupilot":
            vehicle = f"tcpout:127.0.0.1:{fc.companion_port}"
        else:
            vehicle = f"udpout:127.0.0.1:{fc.companion_port}"
        self.log_path = tmp / f"companion-{time.monotonic_ns()}.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [str(BIN), "companion", "--behind-fc", "--quiet", "--state-dir", str(tmp / "state"),
             "--vehicle", vehicle, *boat, *extra],
            cwd=REPO, stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )

    def text(self):
        self.log.flush()
        return self.log_path.read_text()[-3000:]

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)
        self.log.close()


def flight_controller(kind, **kw):
    """A fresh flight controller of `kind` with only the ground station connected."""
    if kind == "ardupilot":
        return FC(connect_companion=False, **kw)
    return EmulatorFC(connect_companion=False, **kw)


@pytest.fixture(params=["ardupilot", "emulator"])
def fc_and_companion(request, tmp_path):
    fc = flight_controller(request.param)
    companions = []

    def start(*extra):
        c = Companion(fc, tmp_path, *extra)
        companions.append(c)
        return c

    try:
        yield fc, start
    finally:
        for c in companions:
            if c.proc.poll() is None:
                c.kill()
        fc.stop()


def from_companion(m):
    return m.get_srcSystem() == 1 and m.get_srcComponent() == COMPANION


def texts_since(fc, start):
    return [m.text for m in fc.gcs.since(start, "STATUSTEXT")]


def wait_text(fc, start, needle, timeout, companion=None):
    m, _ = fc.gcs.wait("STATUSTEXT", timeout, lambda t: needle in t.text, start=start, fail=False)
    assert m is not None, (
        f"no STATUSTEXT '{needle}' within {timeout} s; saw {texts_since(fc, start)[-12:]}"
        + (f"\ncompanion log:\n{companion.text()}" if companion else ""))
    return m


def sail_in_auto(fc):
    assert fc.upload_mission(MISSION) == M.MAV_MISSION_ACCEPTED
    fc.wait_armable_and_arm()
    fc.set_mode(AUTO)


def commanded_pairs(fc, start, end=None):
    """(SERVO_OUTPUT_RAW, the companion's latest SmpcRud/SmpcSail before it) over gcs messages."""
    rud = sail = None
    pairs = []
    for m in fc.gcs.since(start)[: None if end is None else end - start]:
        t = m.get_type()
        if t == "NAMED_VALUE_FLOAT" and from_companion(m):
            if m.name == "SmpcRud":
                rud = m.value
            elif m.name == "SmpcSail":
                sail = m.value
        elif t == "SERVO_OUTPUT_RAW" and rud is not None and sail is not None:
            pairs.append((m, rud, sail))
    return pairs


def test_the_companion_steers_through_the_script_and_the_fc_takes_over_when_it_dies(fc_and_companion):
    fc, start_companion = fc_and_companion
    comp = start_companion()
    start = fc.gcs.mark()
    sail_in_auto(fc)
    wait_text(fc, start, "Mission read from FC", 30, comp)
    wait_text(fc, start, "sailmpc: companion steering", 30, comp)
    # Ten seconds of the FC's clock under the companion's commands.
    t0 = fc.fc_time_us()
    fc.servo(timeout=30, cond=lambda s: s.time_usec > t0 + 10e6)
    pairs = commanded_pairs(fc, start)
    assert len(pairs) >= 50, f"{len(pairs)} servo samples with companion values; {comp.text()}"
    # The FC's outputs are the companion's: each sample equals the companion's last command, but
    # for the sample or two in flight when a new one goes out.
    same = sum(1 for s, r, sl in pairs if s.servo1_raw == round(r) and s.servo4_raw == round(sl))
    assert same >= 0.8 * len(pairs), (
        f"only {same} of {len(pairs)} SERVO_OUTPUT_RAW samples carry the companion's pulses: "
        f"{[(s.servo1_raw, s.servo4_raw, r, sl) for s, r, sl in pairs[-8:]]}")
    assert fc.mode() == AUTO and fc.armed()
    print(f"\nservo samples with the companion's pulses: {same} of {len(pairs)}")

    # Killed mid-leg: the FC has its outputs back within 1 s of its clock, and sails on.
    last_cmd = [m for m in fc.gcs.since(start, "NAMED_VALUE_FLOAT")
                if from_companion(m) and m.name == "SmpcRud"][-1]
    killed = fc.gcs.mark()
    t_kill = fc.fc_time_us()
    comp.kill()
    released = wait_text(fc, killed, "sailmpc: companion released", 15)
    i = fc.gcs.msgs.index(released)
    before = [m for m in fc.gcs.since(0)[:i] if m.get_type() == "SERVO_OUTPUT_RAW"]
    handback_s = (before[-1].time_usec - t_kill) / 1e6
    assert handback_s <= 1.0, f"outputs back {handback_s:.2f} s (FC clock) after the kill"
    print(f"hand-back after SIGKILL: at most {handback_s:.2f} s of the FC's clock "
          f"(last rudder command {last_cmd.value:.0f} us)")
    assert fc.mode() == AUTO and fc.armed(), "the flight controller carries on in AUTO"


def test_hold_from_the_ground_station_stops_the_companion(fc_and_companion):
    fc, start_companion = fc_and_companion
    comp = start_companion()
    start = fc.gcs.mark()
    sail_in_auto(fc)
    wait_text(fc, start, "sailmpc: companion steering", 40, comp)
    hold = fc.gcs.mark()
    fc.set_mode(HOLD)
    wait_text(fc, hold, "sailmpc: companion released", 10, comp)
    wait_text(fc, hold, "Companion standby: FC not armed in AUTO", 10, comp)
    # The companion commands nothing in HOLD: no SmpcRud after its standby text.
    quiet = fc.gcs.mark()
    t0 = fc.fc_time_us()
    fc.servo(timeout=20, cond=lambda s: s.time_usec > t0 + 5e6)
    sent = [m for m in fc.gcs.since(quiet, "NAMED_VALUE_FLOAT") if from_companion(m)]
    assert sent == [], f"companion commanded in HOLD: {sent[:4]}"


def test_the_companions_parameters_are_reached_through_the_fc(fc_and_companion):
    fc, start_companion = fc_and_companion
    comp = start_companion()
    wait_text(fc, 0, "Companion standby", 30, comp)
    start = fc.gcs.mark()
    fc.gcs.send("param_request_read_send", 1, COMPANION, b"MPC_N", -1)
    v, _ = fc.gcs.wait("PARAM_VALUE", 10, lambda p: from_companion(p) and p.param_id == "MPC_N",
                       start=start, what="PARAM_VALUE MPC_N from component 191")
    assert v.param_value == 10
    start = fc.gcs.mark()
    fc.gcs.send("param_set_send", 1, COMPANION, b"MPC_N", 12, M.MAV_PARAM_TYPE_INT32)
    v, _ = fc.gcs.wait("PARAM_VALUE", 10, lambda p: from_companion(p) and p.param_id == "MPC_N",
                       start=start, what="PARAM_VALUE answering PARAM_SET")
    assert v.param_value == 12


@pytest.mark.parametrize("kind", ["ardupilot", "emulator"])
def test_without_a_wind_speed_sensor_the_companion_sails_on_the_apparent_wind(tmp_path, kind):
    # WNDVN_SPEED_TYPE 0 (the emulator: `wind_speed_sensor = false`): WIND says 0 m/s; the
    # companion adds its own velocity back.
    if kind == "ardupilot":
        parm = tmp_path / "vane_only.parm"
        parm.write_text("WNDVN_SPEED_TYPE 0\n")
        fc = flight_controller(kind, extra_defaults=[parm])
    else:
        fc = flight_controller(kind, wind_speed_sensor=False)
    comp = None
    try:
        comp = Companion(fc, tmp_path)
        start = fc.gcs.mark()
        fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_WIND, 2)
        w, _ = fc.gcs.wait("WIND", 10, what="WIND")
        assert w.speed == 0, f"WIND speed {w.speed} with no speed sensor"
        sail_in_auto(fc)
        wait_text(fc, start, "sailmpc: companion steering", 40, comp)
        assert "no fresh state or wind" not in " ".join(texts_since(fc, start)[-3:])
    finally:
        if comp is not None:
            comp.kill()
        fc.stop()


@pytest.mark.parametrize("kind", ["ardupilot", "emulator"])
def test_the_companion_sails_a_mission_to_the_end(tmp_path, kind):
    """The first two legs of the paper's four-point mission (a broad reach north-east, then a
    beat north-west 45 deg off the wind) in 3 m/s from the west: the companion sails both legs
    itself, its rudder guard never trips, the flight controller completes the mission. On
    ArduPilot, SIM_Sailboat's boat with MPC_T 0.1: it turns about 127 deg/s at full rudder, and
    the MPC's forward-Euler prediction of that mode is unstable at longer periods
    (results/ardupilot); the emulator sails the companion's own boat with its defaults."""
    if kind == "ardupilot":
        parm = tmp_path / "west_wind.parm"
        parm.write_text("SIM_WIND_DIR 270\nWP_RADIUS 10\n")
        # Speed-up 2, not 5: the loop's wall-clock latency counts that many times over on the
        # FC's clock, and at 5 a 0.1 s control period on a boat this quick lost its grip (a
        # hold ran out, the beat was not finished in 600 s).
        fc = flight_controller(kind, speedup=2, extra_defaults=[parm])
        extra = ("--set", "MPC_T=0.1")
    else:
        # The scenario's wind is from 270 at 3 m/s already, WP_RADIUS 10 the default.
        fc = flight_controller(kind)
        extra = ()
    comp = None
    try:
        comp = Companion(fc, tmp_path, *extra)
        start = fc.gcs.mark()
        fc.wait_armable_and_arm()
        legs = [(36.0664 + 100 / 111_195, 120.37 + 100 / (111_195 * 0.80804)),
                (36.0664 + 200 / 111_195, 120.37)]
        assert fc.upload_mission(legs) == M.MAV_MISSION_ACCEPTED
        fc.set_mode(AUTO, timeout=30)
        wait_text(fc, start, "sailmpc: companion steering", 30, comp)
        done, _ = fc.gcs.wait("STATUSTEXT", 150, lambda t: "Mission Complete" in t.text
                              or "Reached waypoint #2" in t.text, start=start, fail=False)
        texts = texts_since(fc, start)
        assert done is not None, f"mission not completed; saw {texts[-12:]}\n{comp.text()}"
        assert not any("stop-to-stop" in t or "companion released" in t for t in texts), (
            f"the companion let go before the end: {texts}")
        reached = [t for t in texts if t.startswith("Reached waypoint")]
        print(f"\n{reached}; companion: {comp.text().splitlines()[-3:]}")
    finally:
        if comp is not None:
            comp.kill()
        fc.stop()
