#!/usr/bin/env python3
"""Sail the paper's four-point mission on ArduPilot's own SITL sailboat (`--model sailboat`,
libraries/SITL/SIM_Sailboat.cpp) and record the track: ArduPilot's own sailing alone, or with a
companion process on SERIAL1 (`--companion CMD...`).

It uses the project's harness (tests/pymavlink/ardupilot_fc.py, class FC): the firmware in
../shared/ardupilot, a temporary working directory with sailmpc_servo.lua installed, defaults
rover.parm, sailboat.parm, ardupilot/sailmpc.parm, plus a file written here with the wind
(SIM_WIND_SPD, SIM_WIND_DIR) and WP_RADIUS. Then: upload the mission (read from a QGC WPL 110
file, default scenarios/four_point.waypoints), arm, AUTO, record until MISSION_CURRENT says the mission
is complete (or a bound on the FC's clock / the wall clock runs out), and write to --out:

  track.csv     one row per GLOBAL_POSITION_INT: FC time, lat/lon, north/east from home (m),
                speed, heading, roll/pitch/yaw (ATTITUDE), SERVO1/SERVO4 (SERVO_OUTPUT_RAW),
                the mission item being sailed to, its leg's cross-track (m)
  events.csv    MISSION_CURRENT changes, MISSION_ITEM_REACHED and STATUSTEXT, on the FC's clock
  summary.json  arrival time at each mark (FC clock, s since AUTO and since boot), mean and max
                |cross-track| per leg, tacks (heading crossing the true wind direction) and
                gybes (crossing the downwind direction), max |roll|, the wind and the command
  summary.txt   the same, readable
  ardurover.log, companion.log

With --companion the summary also says who sailed (key "companion_control"): the FC's script's
"sailmpc: companion steering" / "sailmpc: companion released" STATUSTEXTs as intervals (FC
time since AUTO), the companion's own STATUSTEXTs (source component 191, e.g. its rudder
guard's "Rudder stop-to-stop: companion hands back to FC") and when the guard tripped, for each
leg the seconds the companion steered out of the leg's duration, the rudder the companion
commanded (its NAMED_VALUE_FLOAT SmpcRud, when the FC routes it to the ground station: count,
largest gap on the FC clock, share at the stops) and the companion's exit line from
companion.log. --stop-on-handback S ends the run S seconds (FC time) after the companion hands
back (end "handback"): the rest would be ArduPilot alone, which the baseline already measures.
The wall time of the AUTO part and its ratio to the FC time are recorded too (does the run keep
up with --speedup?).
SIGINT / SIGTERM during the mission end the recording (end "interrupted"); the summary is still
written.

Cross-track of leg k is the signed flat-earth distance (m, positive = right of the track) from
the straight line mark k-1 -> mark k, where mark 0 is home (the mission's item 0), over the
samples while MISSION_CURRENT.seq == k.

Times: every message is stamped with the FC's clock, the time_boot_ms of the latest
GLOBAL_POSITION_INT / ATTITUDE (or SERVO_OUTPUT_RAW time_usec) received on the same link at or
before it (MISSION_CURRENT and MISSION_ITEM_REACHED carry no time of their own). Streams are
asked for with SET_MESSAGE_INTERVAL, in the FC's time: GLOBAL_POSITION_INT, ATTITUDE 5 Hz,
SERVO_OUTPUT_RAW 5 Hz, MISSION_CURRENT 2 Hz, WIND 1 Hz.

--companion CMD...: every argument after it is the companion's command line, started after the
FC is up, with the text PORT replaced by the FC's SERIAL1 TCP port (the companion connects to
it). E.g.

  --companion target/release/sailmpc companion --behind-fc \
      --vehicle tcpout:127.0.0.1:PORT --boat boats/ardupilot_sailboat.toml

The companion's output goes to companion.log; if it fails to start or exits, that is recorded in
the summary and the run carries on as ArduPilot alone. It is stopped (by its pid) at the end.
Note that the SITL's --speedup is wall-clock based: a companion that runs on wall time sees the
boat move N times too fast, so with --companion the default speed-up is 1.

Run with the project's venv: .venv/bin/python tools/ardupilot_sail.py --out out/ardupilot/run1
"""

import argparse
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "pymavlink"))
os.environ.setdefault("MAVLINK20", "1")

import ardupilot_fc  # noqa: E402
from ardupilot_fc import AUTO, FC, FC_COMPID, FC_SYSID, M  # noqa: E402
from wpl import read_wpl  # noqa: E402  (tools/, beside this script)

EARTH_R = 6378137.0  # m, WGS84 equatorial radius (flat-earth conversion)


def ne(lat0, lon0, lat, lon):
    """Flat-earth (north, east) metres of (lat, lon) from (lat0, lon0)."""
    n = math.radians(lat - lat0) * EARTH_R
    e = math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0))
    return n, e


def wrap180(a):
    return (a + 180.0) % 360.0 - 180.0


def cross_track(a, b, p):
    """Signed distance of p from the line a->b (north, east); positive = right of the track."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dn, de)
    if length == 0:
        return math.hypot(p[0] - a[0], p[1] - a[1])
    return (dn * (p[1] - a[1]) - de * (p[0] - a[0])) / length


def parse_args(argv):
    # Split off --companion CMD... first: everything after it belongs to the companion.
    companion = None
    if "--companion" in argv:
        i = argv.index("--companion")
        companion = argv[i + 1:]
        argv = argv[:i]
        if not companion:
            raise SystemExit("--companion needs a command")
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                epilog="--companion CMD... (last): start CMD with PORT = SERIAL1's TCP port")
    p.add_argument("--out", default="out/ardupilot/run", help="output folder (created)")
    p.add_argument("--waypoints", default=str(REPO / "scenarios" / "four_point.waypoints"),
                   help="QGC WPL 110 mission; item 0 is home")
    p.add_argument("--wind-speed", type=float, default=3.0, help="SIM_WIND_SPD, m/s")
    p.add_argument("--wind-dir", type=float, default=270.0,
                   help="SIM_WIND_DIR, deg the wind comes FROM (the paper's four-point: 270; SITL default 180)")
    p.add_argument("--wp-radius", type=float, default=10.0, help="WP_RADIUS, m (the paper: 10)")
    p.add_argument("--speedup", type=float, default=None,
                   help="SITL --speedup (default 5 alone, 1 with --companion)")
    p.add_argument("--max-sim-s", type=float, default=1200.0,
                   help="give up after this much FC time in AUTO, s")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="extra FC default parameter (repeatable), e.g. SAIL_NO_GO_ANGLE=45")
    p.add_argument("--stop-on-handback", type=float, default=None, metavar="S",
                   help="with --companion: end the run S s (FC time) after the companion hands back "
                        "to the FC (its STATUSTEXT '... hands back to FC': the rudder guard)")
    p.add_argument("--companion-wait", type=float, default=5.0,
                   help="wall seconds to give the companion after starting it, before the mission")
    a = p.parse_args(argv)
    a.companion = companion
    if a.speedup is None:
        a.speedup = 1.0 if companion else 5.0
    return a


class Run:
    def __init__(self, args):
        self.args = args
        # Absolute: the SITL runs in its own folder and reads the defaults file from there.
        self.out = Path(args.out).resolve()
        self.out.mkdir(parents=True, exist_ok=True)
        self.items = read_wpl(args.waypoints)
        self.home = (self.items[0].lat, self.items[0].lon)
        self.marks = [(i.lat, i.lon) for i in self.items[1:]]
        self.comp_proc = None
        self.comp_log = None
        self.summary = {"command": " ".join(shlex.quote(x) for x in sys.argv),
                        "wind_speed_m_s": args.wind_speed, "wind_from_deg": args.wind_dir,
                        "wp_radius_m": args.wp_radius, "speedup": args.speedup,
                        "extra_params": args.param, "companion": None}

    # -- set-up --------------------------------------------------------------------------

    def defaults_file(self):
        path = self.out / "run.parm"
        lines = [f"SIM_WIND_SPD {self.args.wind_speed}", f"SIM_WIND_DIR {self.args.wind_dir}",
                 f"WP_RADIUS {self.args.wp_radius}"]
        for kv in self.args.param:
            k, v = kv.split("=", 1)
            lines.append(f"{k.strip()} {v.strip()}")
        path.write_text("\n".join(lines) + "\n")
        return path

    def start_companion(self, port):
        cmd = [c.replace("PORT", str(port)) for c in self.args.companion]
        self.summary["companion"] = {"cmd": cmd, "started": False, "exit_code": None}
        self.comp_log = open(self.out / "companion.log", "w")
        try:
            self.comp_proc = subprocess.Popen(
                cmd, cwd=REPO, stdout=self.comp_log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,
                preexec_fn=ardupilot_fc._die_with_parent if sys.platform == "linux" else None)
        except OSError as e:
            print(f"companion did not start: {e}; the run carries on with ArduPilot alone")
            self.summary["companion"]["error"] = str(e)
            return
        self.summary["companion"]["started"] = True
        print(f"companion pid {self.comp_proc.pid}: {' '.join(cmd)}")
        time.sleep(self.args.companion_wait)
        self.note_companion()

    def note_exit_line(self):
        """The companion's exit line (written when it stops, after the analysis) into the summary."""
        cc = self.summary.get("companion_control")
        if not cc or not (self.out / "summary.json").exists():
            return
        try:
            for line in (self.out / "companion.log").read_text(errors="replace").splitlines():
                if line.startswith("companion:"):
                    cc["companion_exit_line"] = line
        except OSError:
            return
        (self.out / "summary.json").write_text(json.dumps(self.summary, indent=2, default=str) + "\n")
        with open(self.out / "summary.txt", "a") as f:
            f.write(f"companion exit (after stop): {cc['companion_exit_line']}\n")

    def note_companion(self):
        if self.comp_proc is not None and self.comp_proc.poll() is not None:
            rc = self.comp_proc.returncode
            if self.summary["companion"]["exit_code"] is None:
                print(f"companion exited with {rc} (see companion.log); ArduPilot sails alone")
            self.summary["companion"]["exit_code"] = rc

    def stop_companion(self):
        if self.comp_proc is None:
            return
        self.note_companion()
        if self.comp_proc.poll() is None:
            self.comp_proc.send_signal(signal.SIGINT)
            try:
                self.comp_proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.comp_proc.kill()
                self.comp_proc.wait(timeout=5)
            self.summary["companion"]["stopped_by_script"] = True
        if self.comp_log:
            self.comp_log.close()

    # -- the run -------------------------------------------------------------------------

    def run(self):
        a = self.args
        ardupilot_fc.SPEEDUP = a.speedup
        fc = FC(speedup=a.speedup, extra_defaults=[self.defaults_file()],
                connect_companion=False)
        self.fc = fc
        try:
            return self._sail(fc)
        finally:
            self.stop_companion()
            self.note_exit_line()
            try:
                (self.out / "ardurover.log").write_text(
                    (fc.dir / "ardurover.log").read_text(errors="replace"))
            except OSError:
                pass
            fc.stop()

    def _sail(self, fc):
        a = self.args
        g = fc.gcs
        print(f"FC up: instance {fc.instance}, GCS tcp {fc.gcs_port}, SERIAL1 tcp {fc.companion_port}")
        for msgid, hz in ((M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5), (M.MAVLINK_MSG_ID_ATTITUDE, 5),
                          (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 5), (M.MAVLINK_MSG_ID_MISSION_CURRENT, 2),
                          (M.MAVLINK_MSG_ID_WIND, 1)):
            fc.set_interval(g, msgid, hz)
        if a.companion:
            self.start_companion(fc.companion_port)
        # Arm first (HOLD): as in tests/pymavlink/test_ardupilot_servo_script.py, the mission is
        # uploaded to an armed FC (an upload right after boot went unanswered here).
        arm_s = fc.wait_armable_and_arm(timeout=90)
        ack = None
        for attempt in range(4):
            try:
                ack = fc.upload_mission(self.marks)
                break
            except AssertionError as e:
                print(f"mission upload attempt {attempt + 1}: {e}")
                time.sleep(2.0)
        if ack != M.MAV_MISSION_ACCEPTED:
            raise SystemExit(f"mission refused: MISSION_ACK type {ack}")
        # Check what the FC runs with.
        self.summary["fc_params"] = {}
        for name in ("SIM_WIND_SPD", "SIM_WIND_DIR", "WP_RADIUS", "SAIL_NO_GO_ANGLE", "SAIL_ANGLE_IDEAL",
                     "SAIL_HEEL_MAX", "SAIL_XTRACK_MAX", "SERVO1_FUNCTION", "SERVO4_FUNCTION"):
            start = g.mark()
            g.send("param_request_read_send", FC_SYSID, FC_COMPID, name.encode(), -1)
            m, _ = g.wait("PARAM_VALUE", 5, lambda m, n=name: m.param_id == n, start=start, fail=False)
            self.summary["fc_params"][name] = None if m is None else round(m.param_value, 4)
        print("FC parameters:", self.summary["fc_params"])
        # AUTO needs ArduPilot's position estimate: soon after boot (at speed-up 1 especially) it
        # answers "Flight mode change failed"; keep asking, bounded.
        deadline = time.monotonic() + max(60.0, 300.0 / a.speedup)
        while True:
            try:
                fc.set_mode(AUTO)
                break
            except AssertionError as e:
                if time.monotonic() > deadline:
                    raise
                print(f"AUTO not taken yet ({str(e)[:60]}...), retrying")
        auto_idx = g.mark()
        wall_auto = time.monotonic()
        t_auto = g.last["GLOBAL_POSITION_INT"].time_boot_ms / 1000.0
        print(f"armed after {arm_s:.1f} s wall; AUTO at FC time {t_auto:.1f} s")
        # Wait for completion, bounded on the FC's clock and on the wall clock.
        wall_limit = time.monotonic() + a.max_sim_s / a.speedup * 2.0 + 60.0
        done = "timeout"
        last_seq = len(self.marks)
        i = auto_idx
        t_now = t_auto
        t_handback = None
        # SIGINT / SIGTERM end the recording (end "interrupted") and still write the summary.
        self.stop_requested = False

        def request_stop(signum, frame):
            self.stop_requested = True
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, request_stop)
        while True:
            if self.stop_requested:
                done = "interrupted"
                break
            fc.check_alive()
            self.note_companion()
            m, idx = g.wait(["MISSION_CURRENT", "MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT",
                             "STATUSTEXT"], 1.0, start=i, fail=False)
            if m is None:
                if time.monotonic() > wall_limit:
                    break
                continue
            i = idx + 1
            t = m.get_type()
            if t == "GLOBAL_POSITION_INT":
                t_now = m.time_boot_ms / 1000.0
            if (t == "STATUSTEXT" and a.companion and a.stop_on_handback is not None
                    and t_handback is None and "hands back" in m.text):
                t_handback = t_now
                print(f"companion handed back at FC {t_now - t_auto:.1f} s since AUTO: {m.text}")
            if t_handback is not None and t_now - t_handback >= a.stop_on_handback:
                done = "handback"
                break
            if t == "MISSION_CURRENT" and getattr(m, "mission_state", 0) == M.MISSION_STATE_COMPLETE:
                done = "complete"
                break
            if t == "MISSION_ITEM_REACHED" and m.seq == last_seq:
                done = "complete"
                # Let a little more track come in.
                g.wait("GLOBAL_POSITION_INT", 5, start=i, fail=False)
                break
            if t == "GLOBAL_POSITION_INT" and m.time_boot_ms / 1000.0 - t_auto > a.max_sim_s:
                break
            if time.monotonic() > wall_limit:
                break
        self.summary["end"] = done
        self.summary["wall_s_in_auto"] = round(time.monotonic() - wall_auto, 1)
        self.summary["fc_s_in_auto"] = round(t_now - t_auto, 1)
        self.summary["fc_per_wall"] = round((t_now - t_auto) / max(1e-6, time.monotonic() - wall_auto), 3)
        self.summary["texts"] = fc.gcs.texts(auto_idx)[-30:]
        self.analyse(g.since(0), auto_idx, t_auto)
        return done == "complete"

    # -- analysis ------------------------------------------------------------------------

    def analyse(self, msgs, auto_idx, t_auto):
        home = self.home
        marks_ne = [(0.0, 0.0)] + [ne(home[0], home[1], lat, lon) for lat, lon in self.marks]
        clock = None  # FC time, s, of the latest timed message
        att = servo = None
        seq = None
        rows, events, reached = [], [], {}
        winds = []
        rud_cmds = []  # (FC s, us) the companion's SmpcRud
        for k, m in enumerate(msgs):
            t = m.get_type()
            if t in ("GLOBAL_POSITION_INT", "ATTITUDE"):
                clock = m.time_boot_ms / 1000.0
            elif t == "SERVO_OUTPUT_RAW":
                clock = m.time_usec / 1e6
            if k < auto_idx:
                if t == "ATTITUDE":
                    att = m
                elif t == "SERVO_OUTPUT_RAW":
                    servo = m
                elif t == "MISSION_CURRENT":
                    seq = m.seq
                elif t == "STATUSTEXT" and k >= auto_idx - 200:
                    # Texts just before AUTO (the companion engages on the mode change, which
                    # may be seen before the mode's ACK): kept, with t_auto_s < 0.
                    src = m.get_srcComponent()
                    events.append((clock, "STATUSTEXT", "" if src == FC_COMPID else f"comp{src}", m.text))
                continue
            if t == "ATTITUDE":
                att = m
            elif t == "SERVO_OUTPUT_RAW":
                servo = m
            elif t == "WIND":
                winds.append((m.direction, m.speed))
            elif t == "MISSION_CURRENT":
                if m.seq != seq:
                    events.append((clock, "MISSION_CURRENT", m.seq, ""))
                seq = m.seq
            elif t == "MISSION_ITEM_REACHED":
                events.append((clock, "MISSION_ITEM_REACHED", m.seq, ""))
                reached.setdefault(m.seq, clock)
            elif t == "STATUSTEXT":
                src = m.get_srcComponent()
                events.append((clock, "STATUSTEXT", "" if src == FC_COMPID else f"comp{src}", m.text))
            elif t == "NAMED_VALUE_FLOAT" and m.name.rstrip("\x00") == "SmpcRud":
                rud_cmds.append((m.time_boot_ms / 1000.0, m.value))
            elif t == "GLOBAL_POSITION_INT":
                n, e = ne(home[0], home[1], m.lat / 1e7, m.lon / 1e7)
                xt = None
                if seq is not None and 1 <= seq < len(marks_ne):
                    xt = cross_track(marks_ne[seq - 1], marks_ne[seq], (n, e))
                rows.append({
                    "t_s": m.time_boot_ms / 1000.0, "t_auto_s": m.time_boot_ms / 1000.0 - t_auto,
                    "lat": m.lat / 1e7, "lon": m.lon / 1e7, "north_m": n, "east_m": e,
                    "speed_m_s": math.hypot(m.vx, m.vy) / 100.0,
                    "course_deg": math.degrees(math.atan2(m.vy, m.vx)) % 360.0,
                    "hdg_deg": m.hdg / 100.0 if m.hdg != 65535 else float("nan"),
                    "roll_deg": math.degrees(att.roll) if att else float("nan"),
                    "pitch_deg": math.degrees(att.pitch) if att else float("nan"),
                    "yaw_deg": math.degrees(att.yaw) % 360.0 if att else float("nan"),
                    "servo1_us": servo.servo1_raw if servo else 0,
                    "servo4_us": servo.servo4_raw if servo else 0,
                    "wp_seq": seq if seq is not None else -1,
                    "xtrack_m": xt if xt is not None else float("nan"),
                })
        # CSVs
        cols = list(rows[0].keys()) if rows else []
        with open(self.out / "track.csv", "w") as f:
            f.write(",".join(cols) + "\n")
            for r in rows:
                f.write(",".join(f"{r[c]:.7f}" if c in ("lat", "lon") else
                                 (f"{r[c]:.3f}" if isinstance(r[c], float) else str(r[c])) for c in cols) + "\n")
        with open(self.out / "events.csv", "w") as f:
            f.write("t_s,t_auto_s,event,seq,text\n")
            for tc, ev, s, text in events:
                tcs = f"{tc:.3f}" if tc is not None else ""
                tas = f"{tc - t_auto:.3f}" if tc is not None else ""
                f.write(f"{tcs},{tas},{ev},{s},\"{text}\"\n")
        # Summary
        s = self.summary
        s["auto_fc_time_s"] = t_auto
        s["marks"] = []
        for k in range(1, len(marks_ne)):
            leg = [r["xtrack_m"] for r in rows if r["wp_seq"] == k and not math.isnan(r["xtrack_m"])]
            tr = reached.get(k)
            s["marks"].append({
                "seq": k, "north_m": round(marks_ne[k][0], 2), "east_m": round(marks_ne[k][1], 2),
                "reached_fc_s": tr, "reached_since_auto_s": None if tr is None else round(tr - t_auto, 2),
                "leg_mean_abs_xtrack_m": round(sum(abs(x) for x in leg) / len(leg), 2) if leg else None,
                "leg_max_abs_xtrack_m": round(max(abs(x) for x in leg), 2) if leg else None,
                "leg_samples": len(leg),
            })
        # Tacks and gybes: the heading (ATTITUDE yaw) crossing the true wind's from-direction
        # (tack) or the downwind direction (gybe), between consecutive samples less than 90 deg
        # from it.
        wind_from = self.args.wind_dir
        tacks, gybes = [], []
        prev = None
        for r in rows:
            if math.isnan(r["yaw_deg"]):
                continue
            d = wrap180(r["yaw_deg"] - wind_from)
            if prev is not None:
                pd, pt = prev
                if abs(d) < 90 and abs(pd) < 90 and (d > 0) != (pd > 0) and d != 0:
                    tacks.append(round(r["t_auto_s"], 1))
                if abs(d) > 90 and abs(pd) > 90 and (d > 0) != (pd > 0):
                    gybes.append(round(r["t_auto_s"], 1))
            prev = (d, r["t_auto_s"])
        s["tacks"] = len(tacks)
        # ArduPilot announces each tack it starts ("Sailboat: Tacking"); a tack begun just before
        # the last mark may not cross the wind before the run ends.
        s["tacking_statustexts"] = sum(1 for _, ev, _, text in events
                                       if ev == "STATUSTEXT" and "Tacking" in text)
        s["tack_times_since_auto_s"] = tacks
        s["gybes"] = len(gybes)
        s["gybe_times_since_auto_s"] = gybes
        rolls = [abs(r["roll_deg"]) for r in rows if not math.isnan(r["roll_deg"])]
        s["max_abs_roll_deg"] = round(max(rolls), 3) if rolls else None
        sp = [r["speed_m_s"] for r in rows]
        s["mean_speed_m_s"] = round(sum(sp) / len(sp), 3) if sp else None
        s["max_speed_m_s"] = round(max(sp), 3) if sp else None
        if winds:
            s["wind_msg_first_last"] = [winds[0], winds[-1]]
        s["samples"] = len(rows)
        last_tr = reached.get(len(marks_ne) - 1)
        s["mission_time_s"] = None if last_tr is None else round(last_tr - t_auto, 2)
        if self.args.companion:
            s["companion_control"] = self.companion_control(events, reached, rows, rud_cmds, t_auto,
                                                            len(marks_ne) - 1)
        (self.out / "summary.json").write_text(json.dumps(s, indent=2, default=str) + "\n")
        lines = [f"end: {s['end']}; wind {self.args.wind_speed} m/s from {wind_from} deg; "
                 f"speedup {self.args.speedup}; WP_RADIUS {self.args.wp_radius} m",
                 f"AUTO at FC time {t_auto:.2f} s; mission time {s['mission_time_s']} s",
                 "mark  north    east   reached(FC s)  since AUTO  mean|xt|  max|xt|"]
        for mk in s["marks"]:
            lines.append(f"{mk['seq']:>4} {mk['north_m']:7.1f} {mk['east_m']:7.1f}  "
                         f"{mk['reached_fc_s'] if mk['reached_fc_s'] is not None else '-':>12}  "
                         f"{mk['reached_since_auto_s'] if mk['reached_since_auto_s'] is not None else '-':>9}  "
                         f"{mk['leg_mean_abs_xtrack_m']!s:>8} {mk['leg_max_abs_xtrack_m']!s:>8}")
        lines.append(f"tacks {s['tacks']} at {tacks}; gybes {s['gybes']} at {gybes}; "
                     f"'Tacking' STATUSTEXTs {s['tacking_statustexts']}")
        lines.append(f"max |roll| {s['max_abs_roll_deg']} deg; speed mean {s['mean_speed_m_s']} max "
                     f"{s['max_speed_m_s']} m/s; WIND msg (from, speed) first/last {s.get('wind_msg_first_last')}")
        if s["companion"]:
            lines.append(f"companion: {s['companion']}")
        cc = s.get("companion_control")
        if cc:
            lines.append(f"companion steered {cc['steering_intervals_since_auto_s']}; guard tripped "
                         f"{cc['guard_tripped_since_auto_s']}; steered per leg (s of leg s) "
                         f"{cc['steered_per_leg_s']}; SmpcRud {cc['smpc_rud']}")
            lines.append(f"companion texts: {cc['companion_texts']}")
            lines.append(f"companion exit: {cc['companion_exit_line']}")
        lines.append(f"end {s['end']}; FC {s.get('fc_s_in_auto')} s in AUTO in {s.get('wall_s_in_auto')} s wall "
                     f"({s.get('fc_per_wall')}x)")
        (self.out / "summary.txt").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))


    def companion_control(self, events, reached, rows, rud_cmds, t_auto, n_marks):
        """Who sailed: the script's steering/released texts as intervals, the companion's texts."""
        intervals, start = [], None
        comp_texts, tripped = [], None
        t_end = rows[-1]["t_s"] if rows else t_auto
        for tc, ev, src, text in events:
            if ev != "STATUSTEXT" or tc is None:
                continue
            if "sailmpc: companion steering" in text and start is None:
                start = max(tc, t_auto)
            elif "sailmpc: companion released" in text and start is not None:
                intervals.append((start, max(tc, t_auto)))
                start = None
            if src == f"comp{ardupilot_fc.COMPANION_COMPID}":
                comp_texts.append((round(tc - t_auto, 1), text))
                if "stop-to-stop" in text and tripped is None:
                    tripped = tc
        if start is not None:
            intervals.append((start, t_end))
        # Leg k runs from the arrival at mark k-1 (AUTO for k = 1) to the arrival at mark k.
        legs, t0 = [], t_auto
        for k in range(1, n_marks + 1):
            t1 = reached.get(k, t_end if k == n_marks or reached.get(k) is None else None)
            if t1 is None or t1 < t0:
                t1 = t_end
            steer = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in intervals)
            legs.append((round(steer, 1), round(t1 - t0, 1)))
            t0 = t1
        rud = None
        if rud_cmds:
            ts = [t for t, _ in rud_cmds]
            gaps = [b - a for a, b in zip(ts, ts[1:])]
            at_stop = sum(1 for _, v in rud_cmds if abs(v - 1500) >= 450)
            rud = {"count": len(rud_cmds), "max_gap_fc_s": round(max(gaps), 2) if gaps else None,
                   "median_gap_fc_s": round(sorted(gaps)[len(gaps) // 2], 3) if gaps else None,
                   "share_at_stops": round(at_stop / len(rud_cmds), 3)}
        exit_line = None
        try:
            for line in (self.out / "companion.log").read_text(errors="replace").splitlines():
                if line.startswith("companion:"):
                    exit_line = line
        except OSError:
            pass
        return {"steering_intervals_since_auto_s": [(round(a - t_auto, 1), round(b - t_auto, 1))
                                                    for a, b in intervals],
                "guard_tripped_since_auto_s": None if tripped is None else round(tripped - t_auto, 1),
                "steered_per_leg_s": legs, "smpc_rud": rud, "companion_texts": comp_texts[-20:],
                "companion_exit_line": exit_line}


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    run = Run(args)
    ok = run.run()
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
