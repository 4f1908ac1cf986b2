#!/usr/bin/env python3
"""Write what pymavlink's DFReader (the reference DataFlash reader) reads from a .BIN, for
tests/identify_ardupilot_bin.rs to compare identify's own reader with: for every message
type, its record count, and every column of its first and last record.

CSV columns: name, which (count | first | last), column, value (numbers as DFReader scales
them, text as it decodes it; `a` arrays and bytes it leaves undecoded are left out).

    .venv/bin/python tools/dfreader_reference.py tests/data/ardupilot/manoeuvre.BIN \
        > tests/data/ardupilot/manoeuvre.BIN.dfreader.csv
"""

import csv
import math
import sys

from pymavlink import DFReader


def main(path):
    r = DFReader.DFReader_binary(path, zero_time_base=True)
    counts, first, last = {}, {}, {}
    while True:
        m = r.recv_msg()
        if m is None:
            break
        t = m.get_type()
        counts[t] = counts.get(t, 0) + 1
        first.setdefault(t, m)
        last[t] = m
    w = csv.writer(sys.stdout, lineterminator="\n")
    w.writerow(["name", "which", "column", "value"])
    for t in sorted(counts):
        w.writerow([t, "count", "", counts[t]])
        for which, m in (("first", first[t]), ("last", last[t])):
            for c in m.get_fieldnames():
                v = getattr(m, c)
                if isinstance(v, bool) or isinstance(v, (bytes, bytearray)) or hasattr(v, "tolist"):
                    continue
                if isinstance(v, float):
                    v = "nan" if math.isnan(v) else repr(v)
                w.writerow([t, which, c, v])


if __name__ == "__main__":
    main(sys.argv[1])
