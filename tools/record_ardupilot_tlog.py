#!/usr/bin/env python3
"""Record a `.tlog` of ArduPilot Rover's own SITL sailboat (`--model sailboat`,
libraries/SITL/SIM_Sailboat.cpp) sailing an AUTO mission alone, the way a ground station logs it,
for `sailmpc identify` (tests/data/ardupilot/, tests/identify_ardupilot.rs).

What it does:
  1. starts ../shared/ardupilot/bin/ardurover in a temporary directory, `--model sailboat
     --speedup S -w`, defaults rover.parm, sailboat.parm (ArduPilot's own SITL defaults) plus a
     file written here with SIM_WIND_SPD, SIM_WIND_DIR and WP_RADIUS;
  2. connects as a ground station on SERIAL0 (system 255, component 190) with pymavlink's
     tlog writer (`setup_logfile`: every received frame behind a big-endian u64 wall-clock
     timestamp in us, as MAVProxy's --logfile writes it), and asks for what MAVProxy asks for
     by default: REQUEST_DATA_STREAM MAV_DATA_STREAM_ALL at 4 Hz (MAVProxy's `streamrate`
     default 4, re-sent every 15 s as MAVProxy does), optionally (--servo-hz) SERVO_OUTPUT_RAW
     at a higher rate with MAV_CMD_SET_MESSAGE_INTERVAL and the whole parameter list
     (PARAM_REQUEST_LIST, MAVProxy's param module on connect);
  3. uploads the mission (QGC WPL 110; default scenarios/four_point.waypoints, the 100 m diamond of
     the project's ArduPilot runs: a reach, a beat, a run), arms, switches to AUTO and logs until
     MISSION_CURRENT passes the last item or --max-sim-s of FC time have passed;
  4. with --bin, disarms (MAV_CMD_COMPONENT_ARM_DISARM, forced) and copies the firmware's own
     DataFlash log (the newest logs/*.BIN of its working directory) there;
  5. stops the firmware (its pid) and writes OUT (the whole log) and, with --trim TRIMMED, a
     copy that keeps only what `identify` reads (HEARTBEAT, ATTITUDE, GLOBAL_POSITION_INT,
     LOCAL_POSITION_NED, SERVO_OUTPUT_RAW, WIND, NAMED_VALUE_FLOAT, and the PARAM_VALUEs of the
     SERVOn_ output parameters), records unchanged and in order, so the test data stays small.

The firmware's stream rates run on its own (simulated) clock, so at --speedup 5 the link carries
five times the messages per wall second; all streams at 4 Hz at speed-up 5 is within what
pymavlink keeps up with here (the firmware's README: all streams at 10 Hz at 10 fell behind).

Run with the project's venv (pymavlink), e.g. the one ./test.sh makes. tests/data/ardupilot/
was made with (about 80 s of wall time each, SITL at speed-up 5):
  # MAVProxy's default rates (SERVO_OUTPUT_RAW at 4 Hz), the four-point mission in AUTO;
  # the first 20 wall seconds (100 s of FC time) kept
  .venv/bin/python tools/record_ardupilot_tlog.py --out out/ardupilot/auto_4hz.tlog \
      --trim tests/data/ardupilot/auto_4hz.tlog --trim-s 20
  # SERVO_OUTPUT_RAW raised to 10 Hz, the MANUAL identification manoeuvre (240 s of FC time)
  .venv/bin/python tools/record_ardupilot_tlog.py --manoeuvre --servo-hz 10 \
      --out out/ardupilot/manoeuvre.tlog --trim tests/data/ardupilot/manoeuvre.tlog
The firmware runs the same way each time here (same arming and waypoint times to 0.1 s), but
the link's timing is wall-clock based, so a new recording is not byte-identical.
"""

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from wpl import read_wpl  # noqa: E402  (tools/, beside this script)

M = mavutil.mavlink
REPO = Path(__file__).resolve().parents[1]
ARDUPILOT = Path(os.environ.get("SAILMPC_ARDUPILOT", REPO.parent / "shared" / "ardupilot"))
HOME = "36.0664,120.37,0,0"
MANUAL, AUTO = 0, 10  # Rover/mode.h
KEEP = {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
        "SERVO_OUTPUT_RAW", "WIND", "NAMED_VALUE_FLOAT"}


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", help="the whole tlog")
    p.add_argument("--from", dest="src", metavar="TLOG",
                   help="record nothing: only trim TLOG (a whole log this script wrote) to --trim")
    p.add_argument("--trim", help="also write the trimmed tlog here")
    p.add_argument("--waypoints", default=str(REPO / "scenarios" / "four_point.waypoints"))
    p.add_argument("--wind-speed", type=float, default=3.0, help="SIM_WIND_SPD, m/s")
    p.add_argument("--wind-dir", type=float, default=270.0, help="SIM_WIND_DIR, deg (from)")
    p.add_argument("--wp-radius", type=float, default=10.0, help="WP_RADIUS, m")
    p.add_argument("--speedup", type=float, default=5.0, help="SITL --speedup")
    p.add_argument("--rate", type=int, default=4, help="MAV_DATA_STREAM_ALL rate, Hz (MAVProxy: 4)")
    p.add_argument("--servo-hz", type=float, default=0.0,
                   help="also ask for SERVO_OUTPUT_RAW at this rate (MAV_CMD_SET_MESSAGE_INTERVAL, "
                        "as identify's refusal of a 4 Hz log says); 0: MAVProxy's defaults only")
    p.add_argument("--manoeuvre", action="store_true",
                   help="instead of the AUTO mission: MANUAL, the identification manoeuvre through "
                        "RC_CHANNELS_OVERRIDE (heading held at each --angles true wind angle, "
                        "rudder zig-zags and sail sweeps on top)")
    p.add_argument("--angles", default="60,90,120,150,-150,-120,-90,-60",
                   help="true wind angles for --manoeuvre, deg (positive: wind over starboard)")
    p.add_argument("--leg-s", type=float, default=30.0, help="FC seconds at each angle")
    p.add_argument("--trim-s", type=float, default=None,
                   help="keep only the first S wall seconds of the log in the trimmed copy")
    p.add_argument("--max-sim-s", type=float, default=600.0, help="FC seconds in AUTO at most")
    p.add_argument("--instance", type=int, default=7, help="SITL -I (ports 5760 + 10 N)")
    p.add_argument("--bin", help="also keep the firmware's own DataFlash log (the newest "
                                 "logs/*.BIN of its working directory, as on the SD card) here")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a further parameter for the defaults file (repeatable), e.g. "
                        "LOG_BITMASK=... or LOG_DISARMED=1")
    return p.parse_args(argv)


def connect(port, deadline):
    while True:
        try:
            return mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                              source_component=190, autoreconnect=False)
        except OSError:
            if time.time() > deadline:
                raise SystemExit(f"no SITL on TCP {port}")
            time.sleep(0.2)


class Recorder:
    def __init__(self, a, conn):
        self.a, self.c = a, conn
        self.boot_ms = 0
        self.mission_seq = 0
        self.last_stream_req = 0.0
        self.texts = []

    def pump(self, seconds):
        """Reads (and so logs) for `seconds` of wall time; keeps the FC clock and state."""
        end = time.time() + seconds
        while time.time() < end:
            m = self.c.recv_match(blocking=True, timeout=0.05)
            if time.time() - self.last_stream_req > 15.0 / self.a.speedup:
                # MAVProxy re-sends its stream request every 15 s (set_stream_rates, msg_period);
                # the interval asked for SERVO_OUTPUT_RAW follows it so that it stays in force.
                self.c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, self.a.rate, 1)
                if self.a.servo_hz:
                    self.c.mav.command_long_send(
                        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 1e6 / self.a.servo_hz, 0, 0, 0, 0, 0)
                self.last_stream_req = time.time()
            if m is None:
                continue
            t = m.get_type()
            if hasattr(m, "time_boot_ms") and m.get_srcComponent() == 1:
                self.boot_ms = max(self.boot_ms, m.time_boot_ms)
            if t == "MISSION_CURRENT":
                self.mission_seq = m.seq
            elif t == "STATUSTEXT":
                self.texts.append((self.boot_ms, m.text))
                print(f"  FC {self.boot_ms / 1000:7.1f} s: {m.text}")
            yield m

    def run_for(self, seconds):
        for _ in self.pump(seconds):
            pass

    def wait_for(self, what, timeout, cond):
        for m in self.pump(timeout):
            if cond(m):
                return m
        raise SystemExit(f"timed out waiting for {what}")

    def upload(self, items):
        self.c.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
        sent = set()
        while True:
            m = self.wait_for("MISSION_REQUEST / ACK", 20.0,
                              lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT",
                                                         "MISSION_ACK"))
            if m.get_type() == "MISSION_ACK":
                if m.type != M.MAV_MISSION_ACCEPTED or len(sent) != len(items):
                    raise SystemExit(f"mission refused: MISSION_ACK type {m.type}")
                return
            seq, frame, cmd, p1, p2, p3, p4, lat, lon, alt = items[m.seq]
            self.c.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4,
                                             int(lat * 1e7), int(lon * 1e7), alt,
                                             M.MAV_MISSION_TYPE_MISSION)
            sent.add(m.seq)


def wrap180(a):
    return (a + 180.0) % 360.0 - 180.0


def manoeuvre(r, a):
    """MANUAL: RC1 steers (1000..2000 us = full left..right), RC3 sheets the mainsail (1500 us
    sheeted in .. 2000 us let out, Sailboat::get_pilot_desired_mainsail). At each true wind
    angle the heading is held by a proportional rudder on ATTITUDE's yaw, with rudder steps of
    +-150 us added every 5 FC seconds (zig-zags) and the sail stepped +-20 deg about half the
    apparent wind angle every 7 FC seconds (sweeps). Overrides are re-sent with every ATTITUDE:
    ArduPilot drops them after RC_OVERRIDE_TIME (3 s of FC time, 0.6 s of wall at speed-up 5)."""
    c = r.c
    angles = [float(x) for x in a.angles.split(",")]
    c.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL)
    start = r.boot_ms
    awa = 90.0
    for m in r.pump(len(angles) * a.leg_s / a.speedup * 3.0 + 30.0):
        t = (r.boot_ms - start) / 1000.0
        leg = int(t // a.leg_s)
        if leg >= len(angles) or t > a.max_sim_s:
            break
        if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "AppWndDir":
            awa = abs(wrap180(m.value))
        if m.get_type() != "ATTITUDE":
            continue
        # The wind comes FROM wind_dir; a true wind angle A over starboard means heading
        # wind_dir - A.
        target = a.wind_dir - angles[leg]
        err = wrap180(target - math.degrees(m.yaw))
        zig = 150 if int(t // 5.0) % 2 == 0 else -150
        rudder = max(1000, min(2000, int(1500 + 12.0 * err + zig)))
        sweep = 20.0 if int(t // 7.0) % 2 == 0 else -20.0
        sail_deg = max(0.0, min(90.0, awa / 2.0 + sweep))
        sheet = int(1500 + 500 * sail_deg / 90.0)
        c.mav.rc_channels_override_send(1, 1, rudder, 0, sheet, 0, 0, 0, 0, 0)
    print(f"manoeuvre done at FC {(r.boot_ms - start) / 1000:.1f} s after MANUAL")


def trim(src, dst, wall_s=None):
    """Copies the records `identify` reads from `src` to `dst`, unchanged and in order."""
    parser = M.MAVLink(None)
    raw = Path(src).read_bytes()
    kept = bytearray()
    pos, n_in, n_out = 0, 0, 0
    # Walk the records ourselves (u64 stamp + frame) so each kept record is byte-identical.
    while pos + 8 < len(raw):
        magic = raw[pos + 8]
        if magic == 0xFD:
            length = 12 + raw[pos + 9] + (13 if raw[pos + 10] & 1 else 0)
            msgid = raw[pos + 8 + 7] | raw[pos + 8 + 8] << 8 | raw[pos + 8 + 9] << 16
        elif magic == 0xFE:
            length = 8 + raw[pos + 9]
            msgid = raw[pos + 8 + 5]
        else:
            raise SystemExit(f"{src}: no MAVLink frame at byte {pos + 8}")
        rec = raw[pos:pos + 8 + length]
        pos += 8 + length
        stamp = int.from_bytes(rec[:8], "big")
        if n_in == 0:
            first = stamp
        if wall_s is not None and stamp - first > wall_s * 1e6:
            break
        n_in += 1
        cls = mavutil.mavlink.mavlink_map.get(msgid)
        name = cls.msgname if cls else None
        keep = name in KEEP
        if name == "PARAM_VALUE":
            msg = parser.parse_char(bytes(rec[8:]))
            keep = msg is not None and msg.param_id.startswith("SERVO")
        if keep:
            kept += rec
            n_out += 1
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    Path(dst).write_bytes(bytes(kept))
    print(f"trimmed {src} ({len(raw)} B, {n_in} records) to {dst} ({len(kept)} B, {n_out} records)")


def main(argv):
    a = parse_args(argv)
    if a.src:
        if not a.trim:
            raise SystemExit("--from needs --trim")
        return trim(a.src, a.trim, a.trim_s)
    if not a.out:
        raise SystemExit("--out is needed (or --from TLOG --trim OUT)")
    items = read_wpl(a.waypoints)
    work = Path(tempfile.mkdtemp(prefix="ap_tlog_"))
    parm = work / "run.parm"
    parm.write_text(f"SIM_WIND_SPD {a.wind_speed}\nSIM_WIND_DIR {a.wind_dir}\n"
                    f"WP_RADIUS {a.wp_radius}\n"
                    # Full left rudder at zero throttle (RC3 1500: sail sheeted in) would disarm
                    # in MANUAL (ARMING_RUDDER 2), and the zig-zags do just that.
                    "ARMING_RUDDER 0\n"
                    + "".join(f"{n} {v}\n" for n, v in (x.split("=", 1) for x in a.param)))
    p = ARDUPILOT / "params"
    cmd = [str(ARDUPILOT / "bin" / "ardurover"), "--model", "sailboat", "--speedup",
           str(a.speedup), "-w", "-I", str(a.instance), "--defaults",
           f"{p / 'rover.parm'},{p / 'sailboat.parm'},{parm}", "--home", HOME]
    print(" ".join(cmd))
    log = open(work / "ardurover.log", "w")
    fc = subprocess.Popen(cmd, cwd=work, stdout=log, stderr=subprocess.STDOUT,
                          stdin=subprocess.DEVNULL, start_new_session=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        c = connect(5760 + 10 * a.instance, time.time() + 20.0)
        c.setup_logfile(str(out), mode="wb")
        r = Recorder(a, c)
        r.wait_for("HEARTBEAT", 20.0, lambda m: m.get_type() == "HEARTBEAT"
                   and m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
        c.mav.param_request_list_send(1, 1)
        r.run_for(10.0)
        r.upload(items)
        print("mission uploaded")
        wall_end = time.time() + 60.0
        while True:
            c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            m = r.wait_for("HEARTBEAT", 5.0, lambda m: m.get_type() == "HEARTBEAT"
                           and m.get_srcComponent() == 1)
            if m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                break
            if time.time() > wall_end:
                raise SystemExit("did not arm")
            r.run_for(1.0)
        if a.manoeuvre:
            manoeuvre(r, a)
            return finish(a, fc, log, c, out, work)
        c.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO)
        auto_ms = r.boot_ms
        print(f"armed, AUTO at FC {auto_ms / 1000:.1f} s")
        last = len(items) - 1
        for m in r.pump(a.max_sim_s / a.speedup * 2.0 + 30.0):
            if r.boot_ms - auto_ms > a.max_sim_s * 1000:
                print("max-sim-s reached")
                break
            if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == last:
                print(f"mission complete at FC {(r.boot_ms - auto_ms) / 1000:.1f} s after AUTO")
                r.run_for(2.0)
                break
        finish(a, fc, log, c, out, work)
    finally:
        stop(fc, log)


def stop(fc, log):
    if fc.poll() is None:
        os.killpg(fc.pid, signal.SIGTERM)
        try:
            fc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(fc.pid, signal.SIGKILL)
    log.close()


def finish(a, fc, log, c, out, work):
    if a.bin:
        # Disarmed, the logger closes its file (with LOG_DISARMED 0 it logs while armed only);
        # stopped while armed, the file ends wherever the writer was.
        c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
        end = time.time() + 2.0
        while time.time() < end:
            c.recv_match(blocking=True, timeout=0.05)
    stop(fc, log)
    c.logfile.close()
    print(f"wrote {out} ({out.stat().st_size} B); firmware output in {work / 'ardurover.log'}")
    if a.bin:
        logs = sorted((work / "logs").glob("*.BIN"), key=lambda f: f.stat().st_mtime)
        if not logs:
            raise SystemExit(f"the firmware wrote no DataFlash log in {work / 'logs'}")
        dst = Path(a.bin)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(logs[-1], dst)
        print(f"wrote {dst} ({dst.stat().st_size} B) from {logs[-1]}")
    if a.trim:
        trim(out, a.trim, a.trim_s)


if __name__ == "__main__":
    main(sys.argv[1:])
