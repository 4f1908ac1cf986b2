"""`sailmpc sim`'s flight controller, the project's stand-in for ArduPilot Rover on a sailboat,
behind the same test interface as `ardupilot_fc.FC` (the real ArduPilot SITL firmware), so that
one conformance test runs against both (test_fc_conformance.py).

`EmulatorFC` starts `sailmpc sim --no-companion` (`$SAILMPC_BIN`, else `target/release/sailmpc`
of this checkout) with its ground-station link and its companion port on free loopback UDP
ports (`--gcs udpin:127.0.0.1:0 --companion-port udpin:127.0.0.1:0`; the ports are read from
its stdout lines `sailmpc: GCS link on ADDR` and `sailmpc: companion port on ADDR`), at the
ArduPilot harness's speed-up (`SPEEDUP`), with a scenario written for the run:
scenarios/four_point.toml with its home at the ArduPilot harness's `HOME`, no mission of its own
beyond that scenario's, and `wind_speed_sensor = false` when asked. It then opens the ground
station (system 255, component 190) on the first and the companion (system 1, component 191) on
the second, as `ardupilot_fc.Link`s (udpout; a reader thread each, every message kept with its
arrival index). Modes, arming and the mission are the flight controller's, asked for with the
same commands as on ArduPilot (`FcHelpers`).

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
SCENARIO = REPO / "scenarios" / "four_point.toml"
PARAMS = REPO / "params" / "physics.parm"


def scenario_text(wind_speed_sensor=True, home=HOME):
    """scenarios/four_point.toml with its [home] at `home` and, when False, `wind_speed_sensor`."""
    text = SCENARIO.read_text()
    # Drop the [home] table (up to the next table or the end) and put ours at the end.
    text = re.sub(r"(?ms)^\[home\]\n.*?(?=^\[|\Z)", "", text)
    text = text.rstrip("\n") + f"\n\n[home]\nlat_deg = {home[0]}\nlon_deg = {home[1]}\n"
    if not wind_speed_sensor:
        # A top-level key: before any table.
        text = "wind_speed_sensor = false\n" + text
    return text


class EmulatorFC(FcHelpers):
    """One running `sailmpc sim --no-companion` with a ground station and a companion connected."""

    kind = "emulator"

    def __init__(self, speedup=SPEEDUP, wind_speed_sensor=True, connect_companion=True):
        if not BIN.exists():
            pytest.fail(f"{BIN} not built: run `cargo build --release` first", pytrace=False)
        self.speedup = speedup
        self.wind_speed_sensor = wind_speed_sensor
        self.dir = Path(tempfile.mkdtemp(prefix="sailmpc-emulator-"))
        self.scenario = self.dir / "scenario.toml"
        self.scenario.write_text(scenario_text(wind_speed_sensor))
        self.out = self.dir / "out"
        args = [
            str(BIN), "sim", "--quiet", "--no-companion", "--gcs", "udpin:127.0.0.1:0",
            "--companion-port", "udpin:127.0.0.1:0", "--speedup", str(speedup),
            "--scenario", str(self.scenario), "--out", str(self.out),
        ]
        self.log_path = self.dir / "sim.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            args, cwd=REPO, stdout=subprocess.PIPE, stderr=self.log, stdin=subprocess.DEVNULL,
            text=True, preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        self.links = []
        self._hb_stop = threading.Event()
        self.gcs = None
        self.companion = None
        self._ports = {}
        self._ports_cv = threading.Condition()
        self._out_thread = threading.Thread(target=self._drain_stdout, daemon=True)
        self._out_thread.start()
        try:
            self.gcs_port = self._port("GCS link", timeout=20.0)
            self.companion_port = self._port("companion port", timeout=20.0)
            self._connect_links(connect_companion,
                                "HEARTBEAT from the emulator on the ground station link",
                                "HEARTBEAT from the emulator on the companion link")
        except BaseException:
            self.stop()
            raise

    # -- process and links ------------------------------------------------------------------

    def _drain_stdout(self):
        for line in self.proc.stdout:
            m = re.match(r"sailmpc: (GCS link|companion port) on 127\.0\.0\.1:(\d+)\b", line)
            if m:
                with self._ports_cv:
                    self._ports[m.group(1)] = int(m.group(2))
                    self._ports_cv.notify_all()
            try:
                self.log.write(line)
            except ValueError:  # closed at teardown
                return
        with self._ports_cv:
            self._ports_cv.notify_all()

    def _port(self, which, timeout):
        with self._ports_cv:
            self._ports_cv.wait_for(lambda: which in self._ports or self.proc.poll() is not None, timeout)
            port = self._ports.get(which)
        if port is None:
            self.check_alive()
            raise AssertionError(f"no `sailmpc: {which} on ...` line from `sailmpc sim` in {timeout} s: "
                                 f"{self.log_text()}")
        return port

    def _link(self, port, sysid, compid):
        self.check_alive()
        link = Link(port, sysid, compid, url=f"udpout:127.0.0.1:{port}")
        self.links.append(link)
        return link

    def check_alive(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"sailmpc sim exited with {self.proc.returncode}: {self.log_text()}")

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

@pytest.fixture(scope="module")
def emulator_fc():
    """A running `sailmpc sim --no-companion` with both links (module scope, as `ardupilot_fc`)."""
    fc = EmulatorFC()
    try:
        yield fc
    finally:
        fc.stop()
