"""MAVProxy, run headless against `sim` the way a user would script it:

    mavproxy.py --master=udpout:127.0.0.1:PORT --target-system=1 --target-component=1 \\
        --non-interactive --no-state \\
        --cmd="set param_ftp 0; wp load scenarios/four_point.waypoints; param fetch; \\
               repeat add 3 script STAGE2"

with the sim listening (`--gcs udpin:127.0.0.1:PORT`). STAGE2 runs `wp list`,
`param show MPC_T` and `mode AUTO`, then schedules STAGE3 (`mode HOLD`); MAVProxy's `--cmd`
runs at start-up, before any packet is read, so the later steps wait on `repeat add` (the
first run of a repeat comes one period later, and each stage starts with `repeat clean`).

Why these options: `--target-system=1` makes `wp load` address its loader to vehicle 1 from
the start (MAVProxy keeps one waypoint loader per target, and with the default target 0 the
loader is replaced by an empty one when the vehicle is detected, so the vehicle's requests
get "Request for bad ..."); `set param_ftp 0` fetches parameters with the parameter protocol
(the vehicle also serves them over MAVLink FTP as @PARAM/param.pck; the form without it is
test_gcs_clients.py's);
`--master=udpout` lets the first commands reach the vehicle before MAVProxy has heard from it.

The test clears the vehicle's mission first (pymavlink), so the AUTO that MAVProxy asks for
is only accepted because its upload arrived, and checks MAVProxy's stdout for each step."""

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from pymavlink import mavutil

from conftest import REPO, WAYPOINTS, cli_param_names, expect, wp_items

M = mavutil.mavlink


def mavproxy_exe():
    """mavproxy.py beside this Python (the .venv of ./test.sh), else on PATH; no skipping:
    tests/pymavlink/requirements.txt installs it."""
    here = Path(sys.executable).parent / "mavproxy.py"
    exe = str(here) if here.exists() else shutil.which("mavproxy.py")
    assert exe, "mavproxy.py not found: pip install -r tests/pymavlink/requirements.txt"
    return exe


def run_mavproxy(cmd, done, timeout=45):
    """Runs MAVProxy `cmd` (headless) until `done(text)` holds on its output or `timeout` s
    pass, then stops it; returns the output."""
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        stdin=subprocess.DEVNULL, start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines = []
    # Collect line by line so the test can stop as soon as the last step shows.
    reader = threading.Thread(target=lambda: [lines.append(l.rstrip("\n")) for l in proc.stdout], daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if done("\n".join(lines)):
                break
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        reader.join(timeout=5)
    out = "\n".join(lines)
    print(out)
    return out


def test_mavproxy_loads_lists_fetches_and_switches_modes(start_sim, tmp_path):
    sim = start_sim(speedup=10)
    conn = sim.connect()
    conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert expect(conn, "MISSION_ACK", 5).type == M.MAV_MISSION_ACCEPTED
    conn.close()
    sim.conns.remove(conn)

    stage2, stage3 = tmp_path / "stage2.txt", tmp_path / "stage3.txt"
    stage2.write_text(
        f"repeat clean\nwp list\nparam show MPC_T\nmode AUTO\nrepeat add 2 script {stage3}\n"
    )
    stage3.write_text("repeat clean\nmode HOLD\n")
    cmd = [
        mavproxy_exe(),
        f"--master=udpout:127.0.0.1:{sim.port}",
        "--target-system=1",
        "--target-component=1",
        "--non-interactive",
        "--no-state",
        f"--cmd=set param_ftp 0; wp load {WAYPOINTS.relative_to(REPO)}; param fetch; "
        f"repeat add 3 script {stage2}",
    ]
    out = run_mavproxy(
        cmd, lambda text: re.search(r"AP: Mode AUTO[\s\S]*AP: Mode HOLD[\s\S]*HOLD>", text)
    )

    # wp load: read the file, sent it, the vehicle accepted it.
    assert re.search(r"Loaded 5 waypoints from .*four_point\.waypoints", out), out
    assert "Sent all 5 waypoints" in out, out
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in out, out
    assert "Request for bad" not in out, out
    assert "Detected vehicle 1:1" in out, out
    # param fetch, then param show.
    assert "Requested parameter list" in out, out
    assert f"Received {len(cli_param_names())} parameters" in out, out
    assert re.search(r"^MPC_T\s+0\.5\s*$", out, re.M), out
    # wp list: the vehicle's five items, as in the file.
    assert "Requesting 5 waypoints" in out, out
    listed = re.findall(
        r"^(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) \S+ p1=\S+ p2=(\S+) .*$", out, re.M
    )
    want = wp_items(WAYPOINTS)
    assert len(listed) == len(want), out
    for (command, frame, lat, lon, p2), w in zip(listed, want):
        assert (int(command), int(frame), float(p2)) == (w["command"], w["frame"], w["param2"])
        assert round(float(lat) * 1e7) == w["x"] and round(float(lon) * 1e7) == w["y"]
    # mode AUTO then mode HOLD: each acknowledged, announced by the vehicle, shown in the prompt.
    assert out.count("Got COMMAND_ACK: DO_SET_MODE: ACCEPTED") == 2, out
    auto, hold = out.index("AP: Mode AUTO"), out.rindex("AP: Mode HOLD")
    assert auto < hold
    assert "AUTO>" in out[auto:hold] and "HOLD>" in out[hold:], out


def test_mavproxy_as_the_readme_runs_it(tmp_path):
    """The README's form: `sim` sends to a UDP port (14550 by default; a free one here) and
    MAVProxy listens there with `--master=udpin:127.0.0.1:PORT`."""
    from conftest import BIN, _die_with_parent, free_udp_port

    port = free_udp_port()
    sim = subprocess.Popen(
        [str(BIN), "sim", "--quiet", "--no-noise", "--speedup", "10",
         "--gcs", f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "out"),
         "--state-dir", str(tmp_path / "state")],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent)
    stage2 = tmp_path / "stage2.txt"
    stage2.write_text("repeat clean\nwp list\nmode HOLD\n")
    cmd = [
        mavproxy_exe(), f"--master=udpin:127.0.0.1:{port}", "--target-system=1",
        "--target-component=1", "--non-interactive", "--no-state",
        f"--cmd=set param_ftp 0; param fetch; repeat add 3 script {stage2}",
    ]
    try:
        out = run_mavproxy(
            cmd,
            lambda text: all(
                x in text for x in ("Got COMMAND_ACK: DO_SET_MODE", "Requesting 5 waypoints", "parameters")
            ) and re.search(r"Received \d+ parameters", text),
        )
    finally:
        sim.kill()
        sim.wait()
    assert "Detected vehicle 1:1" in out, out
    assert f"Received {len(cli_param_names())} parameters" in out, out
    assert "Requesting 5 waypoints" in out, out
    assert "Got COMMAND_ACK: DO_SET_MODE: ACCEPTED" in out, out
