"""ArduPilot Rover's real SITL firmware flying sailmpc's boat: `ardurover --model JSON:127.0.0.1`
on `sailmpc physics --json` (the Fujin boat of scenarios/four_point.toml: held 10 m short of
the origin on heading 315, wind 3 m/s from 270), with ardupilot/fujin.parm as its only
defaults file.

In order, on one firmware run (module fixture): it boots on our replies, the EKF uses GPS and
it arms; the wind vane's apparent wind reaches WIND and AppWndDir; RC overrides in MANUAL move
SERVO1 and SERVO4, and the physics' track shows our rudder and sail where the boat file's servo
map puts those pulses; released, the boat sails; a restarted ArduPilot gets a fresh boat; a
restarted physics is survived (ArduPilot's clock goes on). The pace at full speed is measured.

ArduPilot runs at `--speedup 1000` (its pace is then our round trip, SIM_RATE_HZ 200): about
80 s of its clock a wall second here, so every wait is on its clock (SYSTEM_TIME), the streams
are few (SERVO_OUTPUT_RAW at 2 Hz of its clock), and RC overrides never time out
(RC_OVERRIDE_TIME -1: its default 3 s is 40 ms of wall time at this pace).
"""

import math
import time

import pytest

from ardupilot_fc import FC, FUJIN_PARM, MANUAL, M, JsonPhysics, free_instance

SPEEDUP = 1000
HOME = (36.0664, 120.37, 0, 315)
# scenarios/four_point.toml: wind 3 m/s from 270, heading 315; held 10 m back along it.
WIND_FROM, WIND_SPEED, HEADING = 270.0, 3.0, 315.0
HOLD = (-10 / math.sqrt(2), 10 / math.sqrt(2))
# boats/fujin.toml [servos] (and ardupilot/fujin.parm's SERVO1/SERVO4).
def rudder_deg(us):
    return (us - 1500) / 500 * 35


def sail_deg(us):
    return (us - 1000) / 1000 * 90


class Rig:
    """The physics and the firmware on one instance number, with the wall times of the start."""

    def __init__(self):
        self.t0 = time.monotonic()
        self.instance = free_instance()
        self.physics = JsonPhysics(self.instance, track=self._tmp("track.csv"))
        self.fc = None
        try:
            self.fc = FC(speedup=SPEEDUP, model="JSON:127.0.0.1", defaults=[FUJIN_PARM], script=False,
                         instance=self.instance, servo_hz=2, connect_companion=False,
                         extra_defaults=[self._parm("test.parm", "RC_OVERRIDE_TIME -1\n")], home=HOME)
        except BaseException:
            self.physics.stop()
            raise
        self.fc.set_interval(self.fc.gcs, M.MAVLINK_MSG_ID_SYSTEM_TIME, 2)

    def _tmp(self, name):
        import tempfile
        from pathlib import Path
        if not hasattr(self, "tmp"):
            self.tmp = Path(tempfile.mkdtemp(prefix="sailmpc-json-"))
        return self.tmp / name

    def _parm(self, name, text):
        p = self._tmp(name)
        p.write_text(text)
        return p

    def fc_time_s(self, timeout=5.0):
        """ArduPilot's clock: the next SYSTEM_TIME's time_boot_ms, s."""
        m, _ = self.fc.gcs.wait("SYSTEM_TIME", timeout, what="SYSTEM_TIME")
        return m.time_boot_ms / 1000

    def wait_fc(self, seconds, timeout=20.0):
        """Until ArduPilot's clock has gone on by `seconds`."""
        t = self.fc_time_s()
        self.fc.gcs.wait("SYSTEM_TIME", timeout, lambda m: m.time_boot_ms / 1000 >= t + seconds,
                         what=f"{seconds} s more of ArduPilot's clock")

    def row_at(self, t_s, timeout=10.0, after=False):
        """The track row nearest physics time `t_s` (the first at or after it, with `after`),
        once the track is past it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            rows = self.physics.rows()
            if rows and rows[-1]["t_s"] >= t_s:
                if after:
                    return next(r for r in rows if r["t_s"] >= t_s)
                return min(rows, key=lambda r: abs(r["t_s"] - t_s))
            time.sleep(0.05)
        raise AssertionError(f"no track row past {t_s} s in {timeout} s")

    def stop(self):
        if self.fc is not None:
            self.fc.stop()
        self.physics.stop()
        import shutil
        shutil.rmtree(self.tmp, ignore_errors=True)
        print(f"whole module: {time.monotonic() - self.t0:.1f} s wall")


@pytest.fixture(scope="module")
def rig():
    r = Rig()
    try:
        yield r
    finally:
        r.stop()


def test_boots_on_our_physics_uses_gps_and_arms(rig):
    fc = rig.fc
    m, _ = fc.gcs.wait("STATUSTEXT", 30, lambda t: t.text.startswith("EKF3 IMU0 is using GPS"), start=0,
                       what='"EKF3 IMU0 is using GPS"')
    gps_wall = m._wall - fc.started
    took = fc.wait_armable_and_arm(timeout=30)
    armed_wall = time.monotonic() - fc.started
    t = rig.fc_time_s()
    print(f"EKF3 IMU0 using GPS {gps_wall:.2f} s wall after ardurover started; armed {armed_wall:.2f} s "
          f"after it started ({took:.2f} s of arming attempts, {fc.undone_arms} undone at once), "
          f"ArduPilot's clock {t:.1f} s")
    hello = rig.physics.wait_line(lambda l: "ArduPilot at 127.0.0.1:" in l, 5, "ArduPilot's address")
    assert "at 200 Hz" in hello or "at 1200 Hz" in hello, hello
    assert fc.armed()


def test_the_vane_gives_ardupilot_the_scenarios_wind(rig):
    fc = rig.fc
    fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_WIND, 2)
    rig.wait_fc(20)  # WNDVN_TRUE_FILT's settling, on ArduPilot's clock
    start = fc.gcs.mark()
    rig.wait_fc(10)
    winds = fc.gcs.since(start, "WIND")
    app = [m.value for m in fc.gcs.since(start, "NAMED_VALUE_FLOAT") if m.name == "AppWndDir"]
    fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_WIND, 0.1)
    assert len(winds) >= 10 and len(app) >= 10, f"{len(winds)} WIND, {len(app)} AppWndDir"

    def mean_deg(values):
        s = sum(math.sin(math.radians(v)) for v in values)
        c = sum(math.cos(math.radians(v)) for v in values)
        return math.degrees(math.atan2(s, c))

    direction = mean_deg([w.direction for w in winds]) % 360
    speed = sum(w.speed for w in winds) / len(winds)
    apparent = mean_deg(app)
    print(f"held: WIND {direction:.1f} deg {speed:.2f} m/s, AppWndDir {apparent:.1f} deg "
          f"({len(winds)} WIND over 10 s of ArduPilot's clock)")
    assert abs((direction - WIND_FROM + 180) % 360 - 180) < 3, f"WIND from {direction:.1f}, want {WIND_FROM}"
    assert abs(speed - WIND_SPEED) < 0.3, f"WIND speed {speed:.2f}, want {WIND_SPEED}"
    want = (WIND_FROM - HEADING + 180) % 360 - 180  # -45: 45 deg on the port bow
    assert abs(apparent - want) < 3, f"AppWndDir {apparent:.1f}, want {want}"


def test_rc_pulses_move_our_rudder_and_sail_as_the_servo_map_says(rig):
    fc = rig.fc
    fc.pilot_steers()  # armed in MANUAL: RC input drives SERVO1 (steering) and SERVO4 (sail, RC3)
    ignore = 65535
    seen = []
    # RC3 (throttle, centred at 1500) is the mainsail in MANUAL: above centre eases it.
    for chan1, chan3 in [(1800, 1600), (1250, 1850)]:
        t_end = rig.fc_time_s() + 3
        while True:
            fc.gcs.send("rc_channels_override_send", 1, 1, chan1, ignore, chan3, ignore, ignore, ignore,
                        ignore, ignore)
            s = fc.servo(5)
            if s.time_usec / 1e6 >= t_end:
                break
        settled = fc.servo(5)
        row = rig.row_at(settled.time_usec / 1e6)
        seen.append((chan1, chan3, settled.servo1_raw, settled.servo4_raw, row["rudder_deg"], row["sail_deg"]))
        print(f"RC1 {chan1} RC3 {chan3}: SERVO1 {settled.servo1_raw} SERVO4 {settled.servo4_raw} us; "
              f"track at {row['t_s']:.2f} s: rudder {row['rudder_deg']:.2f} sail {row['sail_deg']:.2f} deg")
        assert abs(row["rudder_deg"] - rudder_deg(settled.servo1_raw)) < 0.1, seen[-1]
        assert abs(row["sail_deg"] - sail_deg(settled.servo4_raw)) < 0.1, seen[-1]
    fc.gcs.send("rc_channels_override_send", 1, 1, 0, 0, 0, 0, 0, 0, 0, 0)  # released
    (_, _, r1, s1, rud1, sail1), (_, _, r2, s2, rud2, sail2) = seen
    assert r1 > 1600 and r2 < 1400, f"SERVO1 did not follow RC1: {seen}"
    assert s2 - s1 > 200, f"SERVO4 did not follow RC3: {seen}"
    assert rud1 > 10 and rud2 < -10 and sail2 - sail1 > 20, f"the track did not move: {seen}"


def test_released_the_boat_is_pushed_to_the_start_and_sails(rig):
    rig.physics.release()
    line = rig.physics.wait_line(lambda l: "released at" in l, 5, "the release")
    start_s = float(line.rsplit("starts at ", 1)[1].split()[0])
    row = rig.row_at(start_s, after=True)
    print(f"{line}; the track at {row['t_s']:.3f} s: N {row['north_m']:.3f} E {row['east_m']:.3f}, "
          f"surge {row['surge_m_s']:.3f}, {row['phase']}")
    assert row["phase"] == "sailing"
    # At most one 50 ms track interval past the start at 2 m/s.
    assert row["t_s"] - start_s <= 0.05 + 1e-6, row
    assert math.hypot(row["north_m"], row["east_m"]) < 0.11, row
    assert abs(row["surge_m_s"] - 2.0) < 0.02, row
    before = [r for r in rig.physics.rows() if start_s - 10 < r["t_s"] < start_s]
    assert before and all(r["phase"] == "launch" for r in before), "pushed for the 10 s before"
    assert all(abs(r["surge_m_s"] - 0.2 * (r["t_s"] - start_s + 10)) < 1e-3 for r in before), before[:3]
    rig.wait_fc(20)
    t = rig.fc_time_s()
    row = rig.row_at(t)
    moved = math.hypot(row["north_m"] - HOLD[0], row["east_m"] - HOLD[1])
    print(f"{t - start_s:.0f} s after the start: N {row['north_m']:.1f} E {row['east_m']:.1f}, "
          f"{moved:.1f} m from where it was held")
    assert moved > 20, row


def test_a_restarted_ardupilot_gets_a_fresh_boat(rig):
    fc = rig.fc
    before = rig.physics.rows()[-1]
    assert before["phase"] == "sailing", before
    fc.restart()
    rig.physics.wait_line(lambda l: "ArduPilot restarted" in l, 10, "the restart")
    fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_SYSTEM_TIME, 2)
    fc.gcs.wait("STATUSTEXT", 30, lambda t: t.text.startswith("EKF3 IMU0 is using GPS"), start=0,
                what='"EKF3 IMU0 is using GPS" after the restart')
    # GLOBAL_POSITION_INT, not LOCAL_POSITION_NED: the EKF's origin is where its first GPS fix
    # found the boat (held), not --home, from which the physics' positions are.
    fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 2)
    rig.wait_fc(5)
    pos, _ = fc.gcs.wait("GLOBAL_POSITION_INT", 10, what="GLOBAL_POSITION_INT")
    t = pos.time_boot_ms / 1000
    metres = 6378137 * math.pi / 180  # ArduPilot's Location offsets, per degree of latitude
    north = (pos.lat / 1e7 - HOME[0]) * metres
    east = (pos.lon / 1e7 - HOME[1]) * metres * math.cos(math.radians(HOME[0]))
    row = rig.row_at(t)
    print(f"before the restart: {before['t_s']:.1f} s, N {before['north_m']:.1f} E {before['east_m']:.1f} "
          f"{before['phase']}; after, at {t:.1f} s: ArduPilot N {north:.2f} E {east:.2f} from home, the track "
          f"N {row['north_m']:.2f} E {row['east_m']:.2f} {row['phase']}")
    assert t < before["t_s"], "ArduPilot's clock started again"
    assert row["phase"] == "held" and abs(row["north_m"] - HOLD[0]) < 1e-3 and abs(row["east_m"] - HOLD[1]) < 1e-3
    assert math.hypot(north - HOLD[0], east - HOLD[1]) < 2.0, "ArduPilot sees the boat where it is held"

def test_a_restarted_physics_is_survived(rig):
    fc = rig.fc
    t_before = rig.fc_time_s()
    out = rig.physics.stop()
    counters = next((l for l in out if " frames, " in l), None)
    print(f"the physics' end: {counters}")
    assert counters is not None and " 1 ArduPilot restarts" in counters, out[-5:]
    time.sleep(1.5)  # ArduPilot waits, resending its frame about once a second
    rig.physics = JsonPhysics(rig.instance, track=rig._tmp("track-2.csv"))
    hello = rig.physics.wait_line(lambda l: "ArduPilot at 127.0.0.1:" in l, 10, "ArduPilot's resent frame")
    frame = int(hello.split(", frame ")[1].split()[0])
    rig.wait_fc(10)
    t_after = rig.fc_time_s()
    log = fc.log_text()
    print(f"{hello}; ArduPilot's clock {t_before:.1f} s before, {t_after:.1f} s after")
    assert frame > 1000, "ArduPilot went on counting: not a restart of its own"
    assert "Detected physics reset" in log, log[-1500:]
    assert t_after > t_before + 10


def test_pace_at_full_speed(rig):
    """Not a pass/fail figure: ArduPilot's clock against the wall while armed and held."""
    fc = rig.fc
    if not fc.armed():
        fc.wait_armable_and_arm(timeout=30)
    w0, t0 = time.monotonic(), rig.fc_time_s()
    time.sleep(5)
    w1, t1 = time.monotonic(), rig.fc_time_s()
    rate = (t1 - t0) / (w1 - w0)
    print(f"pace: {rate:.1f} s of ArduPilot's clock per wall second, {rate * 200:.0f} frames per wall "
          f"second at SIM_RATE_HZ 200 (--speedup {SPEEDUP})")
    assert rate > 5
