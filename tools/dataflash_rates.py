#!/usr/bin/env python3
"""Messages per second in an ArduPilot DataFlash log (.BIN), per message type and instance
(the I or C column of IMU, XKF1, GPS, ...), over each stream's own span, read with pymavlink's
DFReader; then the logging parameters and the SERVOn_FUNCTIONs the log records.

    .venv/bin/python tools/dataflash_rates.py out/ardupilot/manoeuvre.BIN [--only ATT,IMU,...]
"""

import argparse
import collections
import sys

from pymavlink import DFReader


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("bin")
    p.add_argument("--only", default=None, help="comma-separated message names")
    a = p.parse_args(argv)
    only = set(a.only.split(",")) if a.only else None
    r = DFReader.DFReader_binary(a.bin, zero_time_base=True)
    count, first, last, instances = collections.Counter(), {}, {}, collections.defaultdict(set)
    params = {}
    while True:
        m = r.recv_msg()
        if m is None:
            break
        t = m.get_type()
        if t == "PARM":
            params[m.Name] = m.Value
        inst = getattr(m, "I", getattr(m, "C", None)) if t not in ("PARM", "FMT") else None
        instances[t].add(inst)
        ts = getattr(m, "TimeUS", None)
        count[t] += 1
        if ts is not None:
            first.setdefault(t, ts)
            last[t] = ts
    span = (max(last.values()) - min(first.values())) / 1e6
    print(f"{a.bin}: {sum(count.values())} records over {span:.1f} s")
    print("| message | records | instances | per instance, /s |")
    print("|---|---|---|---|")
    for t, n in sorted(count.items(), key=lambda kv: (-kv[1], kv[0])):
        if only and t not in only:
            continue
        k = len(instances[t]) if None not in instances[t] else 1
        s = (last.get(t, 0) - first.get(t, 0)) / 1e6
        rate = f"{(n / k - 1) / s:.1f}" if s > 0 and n > k else "-"
        print(f"| {t} | {n} | {k} | {rate} |")
    for k in ("LOG_BITMASK", "LOG_DISARMED", "LOG_FILE_DSRMROT", "LOG_FILE_RATEMAX",
              "SCHED_LOOP_RATE", "EK3_IMU_MASK", "WNDVN_TYPE", "WNDVN_SPEED_TYPE", "SAIL_ENABLE"):
        print(f"{k} {params.get(k)}")
    print(" ".join(f"{k}={int(v)}" for k, v in sorted(params.items())
                   if k.startswith("SERVO") and k.endswith("_FUNCTION") and v))


if __name__ == "__main__":
    main(sys.argv[1:])
