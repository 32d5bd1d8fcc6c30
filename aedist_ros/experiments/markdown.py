"""Number formatting and tables shared by the experiments' markdown reports."""
from __future__ import annotations

from typing import Any


def fmt(v: Any, spec: str = ".4g") -> str:
    """A value for a markdown cell: ``n/a`` for None, yes/no for booleans, numbers with
    ``spec``, anything else as ``str``."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(float(v), spec)
    return str(v)
