#!/usr/bin/env python3
"""Side-by-side table of tools/ardupilot_sail.py runs: one markdown row per run folder
(summary.json, and events.csv / companion.log when the summary predates the companion_control
key). Usage: tools/sbs_table.py RUN_DIR... > table.md"""
import csv
import json
import sys
from pathlib import Path


def control_from_events(d, t_auto):
    """Guard trip / steering intervals from events.csv (runs written before companion_control)."""
    steer, start, trip = [], None, None
    ev = d / "events.csv"
    if not ev.exists():
        return None
    for r in csv.DictReader(open(ev)):
        if r["event"] != "STATUSTEXT" or not r["t_auto_s"]:
            continue
        t = float(r["t_auto_s"])
        if "companion steering" in r["text"] and start is None:
            start = t
        elif "companion released" in r["text"] and start is not None:
            steer.append((start, t))
            start = None
        if "stop-to-stop" in r["text"] and trip is None:
            trip = t
    if start is not None:
        steer.append((start, None))
    return {"steering_intervals_since_auto_s": steer, "guard_tripped_since_auto_s": trip}


def row(d):
    s = json.loads((d / "summary.json").read_text())
    marks = s["marks"]
    arr = " / ".join("-" if m["reached_since_auto_s"] is None else f"{m['reached_since_auto_s']:.1f}" for m in marks)
    xt = [m["leg_mean_abs_xtrack_m"] for m in marks]
    xts = " / ".join("-" if x is None else f"{x:.1f}" for x in xt)
    xsum = sum(x for x in xt if x is not None)
    cc = s.get("companion_control") or (control_from_events(d, s["auto_fc_time_s"]) if s.get("companion") else None)
    if cc:
        trip = cc.get("guard_tripped_since_auto_s")
        trip = "no" if trip is None else f"yes, {trip:.1f} s"
        legs = cc.get("steered_per_leg_s")
        legs = " / ".join(f"{a:.0f}/{b:.0f}" for a, b in legs) if legs else "-"
        rud = cc.get("smpc_rud") or {}
        rud = f"{rud.get('share_at_stops', '-')}" if rud else "-"
    else:
        trip, legs, rud = "(no companion)", "FC all", "-"
    return (f"| {d.name} | {s['end']} | {trip} | {legs} | {arr} | {xts} | {xsum:.1f} | {s['tacks']} "
            f"| {s.get('fc_per_wall', '-')} | {rud} |")


print("| run | end | guard tripped (s since AUTO) | companion steered, s of leg s (legs 1-4) "
      "| arrivals since AUTO, s (marks 1-4) | mean abs cross-track per leg, m | sum, m | tacks "
      "| FC s per wall s | companion rudder share at stops |")
print("|---|---|---|---|---|---|---|---|---|---|")
for a in sys.argv[1:]:
    print(row(Path(a)))
