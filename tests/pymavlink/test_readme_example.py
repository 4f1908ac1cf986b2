"""The README's pymavlink example, run as a reader would run it: `examples/pymavlink_mission.py`
beside `sailmpc sim`, which sends to the script's UDP port. It must upload the mission from
the WPL file, arm, switch to AUTO and see every waypoint reached and the mission complete."""

import subprocess
import sys

from conftest import BIN, REPO, WAYPOINTS, _die_with_parent, free_udp_port


def test_the_readme_pymavlink_example_sails_the_mission(tmp_path):
    port = free_udp_port()
    sim = subprocess.Popen(
        [str(BIN), "sim", "--quiet", "--no-noise", "--speedup", "50",
         "--gcs", f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "out"),
         "--state-dir", str(tmp_path / "state")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent)
    try:
        script = subprocess.run(
            [sys.executable, str(REPO / "examples" / "pymavlink_mission.py"),
             f"udpin:127.0.0.1:{port}", str(WAYPOINTS)],
            capture_output=True, text=True, timeout=240, cwd=REPO)
    finally:
        sim.kill()
        sim.wait()
    out = script.stdout
    assert script.returncode == 0, script.stderr
    assert "mission upload: MAV_MISSION_ACCEPTED" in out, out
    for seq in (1, 2, 3, 4):
        assert f"reached waypoint {seq}" in out, out
    assert out.rstrip().endswith("mission complete"), out
