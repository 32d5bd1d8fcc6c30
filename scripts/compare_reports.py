#!/usr/bin/env python3
"""Compare two reproduce report.json files, ignoring only the fields named in IGNORED.

    python scripts/compare_reports.py BEFORE/report.json AFTER/report.json

Exit 0 when they are identical but for the ignored fields (every other value equal, the same
keys), 1 with one line per difference otherwise, 2 for unreadable input. The ignored fields are
those that measure time or the machine, and the command line, whose ``--out`` differs between
two runs (it is compared with each run's out folder replaced by ``<out>``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

#: paths ('*' matches any key or list index) whose values are timings or machine load
IGNORED = (
    ("budget", "wall_s"),                          # seconds per part
    ("budget", "wall_s_total"),                    # seconds in all
    ("machine", "load_average_at_start"),          # uptime's load when the run began
    ("guided_maml", "curves", "*", "*", "wall_time"),  # seconds since each training started
)


def _ignored(path: tuple) -> bool:
    return any(len(p) == len(path) and all(a in ("*", b) for a, b in zip(p, path))
               for p in IGNORED)


def differences(a, b, path: tuple = ()) -> list[str]:
    """Every difference between ``a`` and ``b`` outside :data:`IGNORED`, as text lines."""
    if _ignored(path):
        return []
    where = "/".join(map(str, path)) or "(top)"
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{where}: key {k!r} only in {'the first' if k in a else 'the second'}"
               for k in sorted(set(a) ^ set(b))]
        for k in a:
            if k in b:
                out += differences(a[k], b[k], path + (k,))
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} entries vs {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, path + (i,))]
    return [] if a == b and type(a) is type(b) else [f"{where}: {a!r:.80} vs {b!r:.80}"]


def _load(path: str) -> dict:
    rep = json.loads(Path(path).read_text())
    out = str(Path(path).resolve().parent)
    rep["command"] = str(rep.get("command", "")).replace(out, "<out>")
    for given in {str(Path(path).parent), out}:
        rep["command"] = rep["command"].replace(given, "<out>")
    return rep


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: compare_reports.py BEFORE/report.json AFTER/report.json", file=sys.stderr)
        return 2
    try:
        a, b = (_load(p) for p in argv)
    except (OSError, ValueError) as exc:
        print(f"compare_reports: cannot read the reports: {exc}", file=sys.stderr)
        return 2
    diffs = differences(a, b)
    for d in diffs:
        print(d)
    print(f"{len(diffs)} difference(s) outside the ignored timing fields "
          f"({', '.join('.'.join(p) for p in IGNORED)})")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
