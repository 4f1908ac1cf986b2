"""MAVSDK against `sailmpc sim` over a real UDP socket: the `mavsdk` wheel from PyPI (4.x, the
C++ library through ctypes, no server process; pinned in requirements.txt) as a ground station.
It connects, finds the health checks passed and the vehicle armable, uploads a mission with
mission_raw that holds a DO_CHANGE_SPEED and a NAV_LOITER_TIME (as MAVSDK users and its own
examples write them), reads it back, arms, starts it, follows its progress and sees
`is_mission_finished`.

MAVSDK's mission progress follows MISSION_CURRENT, so the do-command (seq 2) never shows as
current: the vehicle goes from 1 to 3, as ArduPilot Rover does."""

import math
import time

import mavsdk
import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.telemetry import Telemetry

from conftest import HOME_LAT, HOME_LON

NAV_WAYPOINT, NAV_LOITER_TIME, DO_CHANGE_SPEED = 16, 19, 178
FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT_INT = 2, 6
DEG_E7_PER_M_NORTH = 1e7 / math.radians(1) / 6378137.0


def located(seq, command, north, east, param1=0.0):
    east_scale = DEG_E7_PER_M_NORTH / math.cos(math.radians(HOME_LAT))
    return MissionItem(
        seq=seq, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, command=command, current=int(seq == 0),
        autocontinue=1, param1=param1,
        x=int(round(HOME_LAT * 1e7 + north * DEG_E7_PER_M_NORTH)),
        y=int(round(HOME_LON * 1e7 + east * east_scale)), z=0.0, mission_type=0,
    )


def plan():
    """Home, 80 m north, a speed change, back south to hold station 10 s, 40 m north: beam
    reaches in the scenario's westerly."""
    return [
        located(0, NAV_WAYPOINT, 0, 0),
        located(1, NAV_WAYPOINT, 80, 0),
        MissionItem(seq=2, frame=FRAME_MISSION, command=DO_CHANGE_SPEED, autocontinue=1,
                    param1=1, param2=1.5, mission_type=0),
        located(3, NAV_LOITER_TIME, 0, 5, param1=10),
        located(4, NAV_WAYPOINT, 40, 0),
    ]


def wait_for(what, cond, timeout):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"{what} not within {timeout} s"
        time.sleep(0.05)


@pytest.fixture
def mavsdk_gcs(start_sim):
    """A sim at 50x and a MAVSDK instance (ground-station type) connected to it by UDP:
    (the first autopilot's System, seconds it took to find it)."""
    sim = start_sim(speedup=50)
    gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        t0 = time.monotonic()
        gcs.add_any_connection(f"udpout://127.0.0.1:{sim.port}")
        system = gcs.first_autopilot(10.0)
        assert system is not None, f"MAVSDK found no autopilot: {sim.log_text()}"
        yield system, time.monotonic() - t0
    finally:
        gcs.destroy()


def test_mavsdk_connects_finds_it_healthy_and_sails_a_mission_raw_plan(mavsdk_gcs):
    system, found_s = mavsdk_gcs
    telemetry, mission, action = Telemetry(system), MissionRaw(system), Action(system)
    t0 = time.monotonic()
    wait_for("health_all_ok", telemetry.health_all_ok, 10)
    healthy_s = time.monotonic() - t0
    assert telemetry.health().is_armable

    items = plan()
    t0 = time.monotonic()
    mission.upload_mission(items)
    upload_s = time.monotonic() - t0
    got = mission.download_mission()
    assert [(i.seq, i.command, i.x, i.y, i.param1) for i in got] == [
        (i.seq, i.command, i.x, i.y, i.param1) for i in items]

    action.arm()
    wait_for("armed", telemetry.armed, 5)
    mission.start_mission()
    progress, finished = [], False
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        p = mission.mission_progress()
        if not progress or progress[-1] != p.current:
            progress.append(p.current)
        if mission.is_mission_finished():
            finished = True
            break
        time.sleep(0.05)
    print(f"MAVSDK {mavsdk.__version__}: autopilot found in {found_s:.2f} s, healthy "
          f"{healthy_s:.2f} s later, upload {upload_s:.2f} s; progress {progress}")
    assert finished, f"mission not finished within 60 s; progress {progress}"
    assert 2 not in progress, "the do-command is never current"
    assert progress[-1] == len(items), progress
    assert 3 in progress, f"the loiter item was sailed: {progress}"
