"""`sailmpc sitl`, the project's emulator of an ArduPilot Rover sailboat, behind the same test
interface as `ardupilot_fc.FC` (the real ArduPilot SITL firmware), so that one conformance test
runs against both (test_fc_conformance.py).

`EmulatorFC` starts `sailmpc sitl` (`$SAILMPC_BIN`, else `target/release/sailmpc` of this
checkout) on a free loopback TCP port (`--endpoint tcpin:127.0.0.1:0`; the port is read from
its first stdout line, `sailmpc sitl: NAME on ADDR ...`), at the ArduPilot harness's speed-up
(`SPEEDUP`), with a scenario written for the run: sitl/four_point.toml with its home at the
ArduPilot harness's `HOME`, and `wind_speed_sensor = false` when asked. Parameters come from
params/sitl.parm. It then opens two TCP connections, the ground station (system 255, component
190) and the companion (system 1, component 191), as `ardupilot_fc.Link`s (a reader thread each,
every message kept with its arrival index).

Differences from ArduPilot's harness that the tests need not know about: the emulator serves
every TCP client alike (there is no SERIAL0/SERIAL1), its stream-rate table is one for all
links, and it has no modes or arming yet (issue 11), so `engage()` has nothing to do and
`disengage()` asks, as of ArduPilot, for a state it cannot reach yet.

Every wait is bounded; the process is killed at teardown, and with the test process
(PR_SET_PDEATHSIG).
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from ardupilot_fc import (  # noqa: E402
    COMPANION_COMPID, COMPANION_SYSID, FC_COMPID, FC_SYSID, GCS_COMPID, GCS_SYSID, HOLD, HOME, SPEEDUP,
    FcHelpers, Link, _die_with_parent,
)

M = mavutil.mavlink
REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("SAILMPC_BIN", REPO / "target" / "release" / "sailmpc"))
SCENARIO = REPO / "sitl" / "four_point.toml"
PARAMS = REPO / "params" / "sitl.parm"


def scenario_text(wind_speed_sensor=True, home=HOME):
    """sitl/four_point.toml with its [home] at `home` and, when False, `wind_speed_sensor`."""
    text = SCENARIO.read_text()
    # Drop the [home] table (up to the next table or the end) and put ours at the end.
    text = re.sub(r"(?ms)^\[home\]\n.*?(?=^\[|\Z)", "", text)
    text = text.rstrip("\n") + f"\n\n[home]\nlat_deg = {home[0]}\nlon_deg = {home[1]}\n"
    if not wind_speed_sensor:
        # A top-level key: before any table.
        text = "wind_speed_sensor = false\n" + text
    return text


class EmulatorFC(FcHelpers):
    """One running `sailmpc sitl` with a ground station and a companion connected."""

    kind = "emulator"

    def __init__(self, speedup=SPEEDUP, wind_speed_sensor=True, connect_companion=True):
        if not BIN.exists():
            pytest.fail(f"{BIN} not built: run `cargo build --release` first", pytrace=False)
        self.speedup = speedup
        self.wind_speed_sensor = wind_speed_sensor
        self.dir = Path(tempfile.mkdtemp(prefix="sailmpc-emulator-"))
        self.scenario = self.dir / "scenario.toml"
        self.scenario.write_text(scenario_text(wind_speed_sensor))
        args = [
            str(BIN), "sitl", "--endpoint", "tcpin:127.0.0.1:0", "--speedup", str(speedup),
            "--scenario", str(self.scenario), "--param-file", str(PARAMS),
        ]
        self.log_path = self.dir / "sitl.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            args, cwd=REPO, stdout=subprocess.PIPE, stderr=self.log, stdin=subprocess.DEVNULL,
            text=True, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self.links = []
        self._hb_stop = threading.Event()
        self.gcs = None
        self.companion = None
        self._first_line = threading.Event()
        self.banner = None
        self._out_thread = threading.Thread(target=self._drain_stdout, daemon=True)
        self._out_thread.start()
        try:
            port = self._port(timeout=20.0)
            self.gcs_port = self.companion_port = port
            self.gcs = self._link(port, GCS_SYSID, GCS_COMPID)
            self._hb_thread = threading.Thread(target=self._heartbeats, daemon=True)
            self._hb_thread.start()
            self.gcs.wait("HEARTBEAT", 20, lambda m: m.get_srcComponent() == FC_COMPID,
                          what="HEARTBEAT from the emulator on the ground station link")
            # As the ArduPilot harness: no streams but what a test asks for, SERVO_OUTPUT_RAW at
            # 20 Hz of the FC's clock (the outputs and the FC's time).
            self._quiet_streams(self.gcs)
            self.set_interval(self.gcs, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 20)
            self.gcs.wait("SERVO_OUTPUT_RAW", 10, what="SERVO_OUTPUT_RAW after SET_MESSAGE_INTERVAL")
            if connect_companion:
                self.companion = self._link(port, COMPANION_SYSID, COMPANION_COMPID)
                self.companion.wait("HEARTBEAT", 20, lambda m: m.get_srcComponent() == FC_COMPID,
                                    what="HEARTBEAT from the emulator on the companion link")
        except BaseException:
            self.stop()
            raise

    # -- process and links ------------------------------------------------------------------

    def _drain_stdout(self):
        for line in self.proc.stdout:
            if self.banner is None:
                self.banner = line.rstrip("\n")
                self._first_line.set()
            try:
                self.log.write(line)
            except ValueError:  # closed at teardown
                return
        self._first_line.set()

    def _port(self, timeout):
        if not self._first_line.wait(timeout) or self.banner is None:
            self.check_alive()
            raise AssertionError(f"no first line from `sailmpc sitl` in {timeout} s: {self.log_text()}")
        m = re.match(r"sailmpc sitl: .* on 127\.0\.0\.1:(\d+)\b", self.banner)
        assert m, f"unexpected first line of `sailmpc sitl`: {self.banner!r}"
        return int(m.group(1))

    def _link(self, port, sysid, compid):
        self.check_alive()
        link = Link(port, sysid, compid)
        self.links.append(link)
        return link

    def check_alive(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"sailmpc sitl exited with {self.proc.returncode}: {self.log_text()}")

    def log_text(self):
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text(errors="replace")[-2000:]

    def stop(self):
        self._hb_stop.set()
        for link in self.links:
            link.close()
        self.links = []
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self._out_thread.join(timeout=2)
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    def variant(self, wind_speed_sensor=True):
        """A second, fresh emulator like this one but for the wind speed sensor."""
        return EmulatorFC(speedup=self.speedup, wind_speed_sensor=wind_speed_sensor)

    # -- flight controller state --------------------------------------------------------------

    def engage(self):
        """Where the companion may steer: the emulator always is (it has no modes yet)."""

    def disengage(self, state):
        """Where the companion may not steer ("disarmed", "armed in HOLD"), asked for as of
        ArduPilot (forced disarm; arm, then MAV_CMD_DO_SET_MODE HOLD) without insisting: the
        emulator has no modes or arming yet (issue 11) and answers UNSUPPORTED, so the gate test
        fails on it (xfail); the day it takes these commands, that test passes and its strict
        xfail says so."""
        if state == "disarmed":
            acks = [self.command(self.gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)]
        elif state == "armed in HOLD":
            acks = [self.command(self.gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                    self.command(self.gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD)]
        else:
            raise ValueError(f"unknown state {state!r}")
        print(f"emulator, {state}: ACK results {[a.result for a in acks]}")
        time.sleep(0.3)  # a HEARTBEAT (1 Hz of the FC's clock) to say so

    def pilot_steers(self):
        """Where the ground station's RC_CHANNELS_OVERRIDE moves the outputs: always here."""


@pytest.fixture(scope="module")
def emulator_fc():
    """A running `sailmpc sitl` with both links (module scope, as `ardupilot_fc`)."""
    fc = EmulatorFC()
    try:
        yield fc
    finally:
        fc.stop()
