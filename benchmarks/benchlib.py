"""What every benchmark shares: the machine line of its JSON object, the ``--out`` option
and the JSON tail (print the object; with ``--out`` also write the same text to that file).

Every benchmark is a script run from anywhere (``python benchmarks/bench_x.py``), so this
folder is first on ``sys.path`` and ``import benchlib`` finds this module.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
from typing import Optional

#: the repository root (paths in help texts are shown relative to it)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def machine(extra: str = "") -> str:
    """Where a figure was measured: architecture, CPU count and the 1-minute load average at
    the call (on a shared machine the load is part of every figure), then ``extra``."""
    line = f"{platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}"
    return f"{line}, {extra}" if extra else line


def add_out_argument(parser: argparse.ArgumentParser, default: Optional[str] = None) -> None:
    """The ``--out FILE`` option every benchmark takes (see :func:`emit`)."""
    where = f" (default {os.path.relpath(default, ROOT)})" if default else ""
    parser.add_argument("--out", default=default,
                        help=f"also write the JSON object to this file{where}")


def emit(result: dict, out: Optional[str] = None, indent: Optional[int] = None) -> dict:
    """Print ``result`` as JSON (``indent`` as for :func:`json.dumps`) and, with ``out``, write
    the same text and a newline to that file (its folder is created; the file is replaced
    whole, through a temporary file). Returns ``result``."""
    text = json.dumps(result, indent=indent)
    if out:
        folder = os.path.dirname(os.path.abspath(out))
        os.makedirs(folder, exist_ok=True)
        tmp = f"{out}.tmp{os.getpid()}"
        with open(tmp, "w") as fh:
            fh.write(text + "\n")
        os.replace(tmp, out)
    print(text)
    return result
