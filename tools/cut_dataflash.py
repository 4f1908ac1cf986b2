#!/usr/bin/env python3
"""Cut an ArduPilot DataFlash log (.BIN) down to test size: the records `sailmpc identify`
reads, unchanged and in file order, optionally thinned and within a time window.

Kept whole: the log's self-description (FMT, FMTU, UNIT, MULT), what says who wrote it and
when it was armed (VER, MSG, ARM, MODE, EV), and the PARM records whose names start with one of
--params. Kept thinned: each --keep NAME[:EVERY[:INSTANCE]] message, every EVERY-th record of
the given instance (the message's I or C column; all instances without it). Records are walked
by their FMT lengths, as DFReader and identify's reader do; bytes that are not a record are
dropped (counted). A record past --to-s or before --from-s (TimeUS, s) is dropped; the
self-description is always kept (with --lean, only the FMT and FMTU of what is kept).

Used for tests/data/ardupilot/*.BIN (see tests/identify_ardupilot_bin.rs for the commands).
"""

import argparse
import struct
import sys
from pathlib import Path

SIZES = {"a": 64, "b": 1, "B": 1, "g": 2, "h": 2, "H": 2, "i": 4, "I": 4, "f": 4, "n": 4, "N": 16,
         "Z": 64, "c": 2, "C": 2, "e": 4, "E": 4, "L": 4, "d": 8, "M": 1, "q": 8, "Q": 8}
STRUCT = {"a": "64s", "b": "b", "B": "B", "g": "e", "h": "h", "H": "H", "i": "i", "I": "I",
          "f": "f", "n": "4s", "N": "16s", "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I",
          "L": "i", "d": "d", "M": "b", "q": "q", "Q": "Q"}
ALWAYS = {"FMT", "FMTU", "UNIT", "MULT", "VER", "MSG", "ARM", "MODE", "EV"}


def cstr(b):
    return b.split(b"\0", 1)[0].decode("ascii", "replace")


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--keep", action="append", default=[], metavar="NAME[:EVERY[:INSTANCE]]")
    p.add_argument("--params", default="SERVO,SAIL_,EK3_IMU,LOG_,WNDVN_",
                   help="comma-separated PARM name prefixes to keep")
    p.add_argument("--from-s", type=float, default=None)
    p.add_argument("--to-s", type=float, default=None)
    p.add_argument("--lean", action="store_true",
                   help="keep only the FMT and FMTU of the messages kept (fuzz seeds)")
    a = p.parse_args(argv)
    keep = {}
    for k in a.keep:
        parts = k.split(":")
        keep[parts[0]] = (int(parts[1]) if len(parts) > 1 else 1,
                          int(parts[2]) if len(parts) > 2 else None)
    prefixes = tuple(x for x in a.params.split(",") if x)
    raw = Path(a.src).read_bytes()
    fmts = {0x80: ("FMT", 89, "BBnNZ", ["Type", "Length", "Name", "Format", "Columns"])}
    seen = {}
    out = bytearray()
    pos, skipped, n_in, n_out = 0, 0, 0, 0
    while pos + 3 <= len(raw):
        if raw[pos] != 0xA3 or raw[pos + 1] != 0x95 or raw[pos + 2] not in fmts:
            pos += 1
            skipped += 1
            continue
        name, length, chars, cols = fmts[raw[pos + 2]]
        rec = raw[pos:pos + length]
        if len(rec) < length:
            break
        pos += length
        n_in += 1
        values = struct.unpack("<" + "".join(STRUCT[c] for c in chars), rec[3:])
        row = dict(zip(cols, values))
        if name == "FMT":
            fmts[row["Type"]] = (cstr(row["Name"]), row["Length"], cstr(row["Format"]),
                                 cstr(row["Columns"]).split(","))
        t = row.get("TimeUS")
        in_window = t is None or ((a.from_s is None or t >= a.from_s * 1e6)
                                  and (a.to_s is None or t <= a.to_s * 1e6))
        if a.lean and name in ("FMT", "FMTU"):
            kind = row["Type"] if name == "FMT" else row["FmtType"]
            described = cstr(row["Name"]) if name == "FMT" else fmts.get(kind, ("",))[0]
            take = described in ALWAYS or described in keep or described == "PARM"
        elif name in ALWAYS:
            take = True
        elif name == "PARM":
            take = in_window and cstr(row["Name"]).startswith(prefixes)
        elif name in keep and in_window:
            every, instance = keep[name]
            inst = row.get("I", row.get("C"))
            if instance is not None and inst != instance:
                take = False
            else:
                k = seen.get((name, inst), 0)
                seen[(name, inst)] = k + 1
                take = k % every == 0
        else:
            take = False
        if take:
            out += rec
            n_out += 1
    Path(a.dst).parent.mkdir(parents=True, exist_ok=True)
    Path(a.dst).write_bytes(bytes(out))
    print(f"cut {a.src} ({len(raw)} B, {n_in} records, {skipped} bytes skipped) to {a.dst} "
          f"({len(out)} B, {n_out} records)")


if __name__ == "__main__":
    main(sys.argv[1:])
