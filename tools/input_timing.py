#!/usr/bin/env python3
"""How the flight controller's own log times the servo outputs against a ground station's
tlog of the same run: RCOU in the DataFlash .BIN (its TimeUS) and SERVO_OUTPUT_RAW in the
.tlog (its time_usec), both on the flight controller's clock.

For each change of the rudder output (SERVO1 by default) in RCOU, the first SERVO_OUTPUT_RAW
at or after it that shows the new pulse is found; the delay between the two is how late the
tlog learns of the change. Prints the intervals of both streams and the delay's quantiles.

    .venv/bin/python tools/input_timing.py RUN.BIN RUN.tlog [--channel 1]
"""

import argparse
import bisect
import statistics
import sys

from pymavlink import DFReader, mavutil


def quantiles(x):
    x = sorted(x)
    q = lambda f: x[min(len(x) - 1, int(f * len(x)))]
    return f"median {q(0.5):.0f}, 90 % {q(0.9):.0f}, max {x[-1]:.0f}"


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("bin")
    p.add_argument("tlog")
    p.add_argument("--channel", type=int, default=1)
    a = p.parse_args(argv)
    col = f"C{a.channel}"
    rcou = []
    r = DFReader.DFReader_binary(a.bin, zero_time_base=True)
    while True:
        m = r.recv_match(type="RCOU")
        if m is None:
            break
        rcou.append((m.TimeUS, getattr(m, col)))
    sor = []
    t = mavutil.mavlink_connection(a.tlog, dialect="ardupilotmega")
    while True:
        m = t.recv_match(type="SERVO_OUTPUT_RAW")
        if m is None:
            break
        if m.get_srcComponent() == 1:
            sor.append((m.time_usec, getattr(m, f"servo{a.channel}_raw")))
    # time_usec is a u32 of microseconds: widen it where it wrapped.
    wrapped, base, prev = [], 0, None
    for tu, v in sor:
        if prev is not None and tu < prev - 2**31:
            base += 2**32
        prev = tu
        wrapped.append((tu + base, v))
    sor = sorted(wrapped)
    iv = lambda s: [(b[0] - a_[0]) / 1000 for a_, b in zip(s, s[1:])]
    print(f"RCOU: {len(rcou)} records, interval {statistics.median(iv(rcou)):.1f} ms (median)")
    print(f"SERVO_OUTPUT_RAW: {len(sor)} reports, interval {statistics.median(iv(sor)):.1f} ms "
          f"(median), {quantiles(iv(sor))}")
    times = [s[0] for s in sor]
    delays, missed = [], 0
    lo, hi = sor[0][0], sor[-1][0]
    for (t0, v0), (t1, v1) in zip(rcou, rcou[1:]):
        if v1 == v0 or not lo <= t1 <= hi:
            continue
        k = bisect.bisect_left(times, t1)
        while k < len(sor) and sor[k][1] != v1:
            k += 1
            if k < len(sor) and sor[k][0] - t1 > 2e6:
                k = len(sor)
        if k >= len(sor):
            missed += 1
            continue
        delays.append((sor[k][0] - t1) / 1000)
    print(f"rudder changes in RCOU: {len(delays) + missed}; shown later by SERVO_OUTPUT_RAW: "
          f"{len(delays)} ({quantiles(delays)} ms after RCOU); never shown (overwritten before "
          f"the next report): {missed}")


if __name__ == "__main__":
    main(sys.argv[1:])
