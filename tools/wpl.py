"""QGC WPL 110 mission files (what QGroundControl and MAVProxy's `wp save` write), read once for
the tools that sail ArduPilot's SITL: one row per item, tab-separated fields
`seq current frame command p1 p2 p3 p4 lat lon alt autocontinue`."""

from collections import namedtuple
from pathlib import Path

Item = namedtuple("Item", "seq frame command p1 p2 p3 p4 lat lon alt")


def read_wpl(path):
    """The items of the QGC WPL file at `path`, in file order (item 0 is home)."""
    lines = Path(path).read_text().split("\n")
    if not lines or not lines[0].startswith("QGC WPL"):
        raise SystemExit(f"{path}: not a QGC WPL file")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        f = line.split()
        if not f:
            continue
        if len(f) < 12:
            raise SystemExit(f"{path}:{n}: {len(f)} fields, a WPL item has 12")
        items.append(Item(int(f[0]), int(f[2]), int(f[3]), *map(float, f[4:11])))
    return items
