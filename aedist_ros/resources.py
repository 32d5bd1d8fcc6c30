"""Locate the package's data (``mjcf/``, ``params/``, ``launch/``) wherever it is installed.

Order: the source tree next to this package (a checkout or an editable install), then the
ament index (``<prefix>/share/aedist_ros`` of a colcon install, found through
``AMENT_PREFIX_PATH``), then ``<sys.prefix>/share/aedist_ros`` (a plain pip install).
"""
from __future__ import annotations

import os
import sys
from functools import lru_cache

PACKAGE = "aedist_ros"
_MARKERS = ("mjcf", "params")


def _has_data(root: str) -> bool:
    return all(os.path.isdir(os.path.join(root, m)) for m in _MARKERS)


@lru_cache(maxsize=None)
def share_dir() -> str:
    """Directory holding ``mjcf/`` and ``params/`` (FileNotFoundError listing where it looked)."""
    tried = []
    source = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tried.append(source)
    if _has_data(source):
        return source
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            cand = os.path.join(prefix, "share", PACKAGE)
            tried.append(cand)
            if _has_data(cand):
                return cand
    cand = os.path.join(sys.prefix, "share", PACKAGE)
    tried.append(cand)
    if _has_data(cand):
        return cand
    raise FileNotFoundError("aedist_ros data (mjcf/, params/) not found; looked in: "
                            + ", ".join(tried))


def data_path(*parts: str) -> str:
    """Path of a data file, e.g. ``data_path('mjcf', 'ant.xml')`` (need not exist)."""
    return os.path.join(share_dir(), *parts)


def params_path(name: str, subdir: str = "") -> str:
    """Resolve a params file: an existing path as given, else ``params/<subdir>/<name>[.yaml]``."""
    if os.path.isfile(name):
        return name
    base = name if name.endswith((".yaml", ".yml")) else name + ".yaml"
    path = data_path("params", subdir, base) if subdir else data_path("params", base)
    if not os.path.isfile(path):
        folder = os.path.dirname(path)
        have = sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".yaml")) \
            if os.path.isdir(folder) else []
        raise FileNotFoundError(f"params file {name!r} not found (looked for {path}); "
                                f"available: {', '.join(have) or 'none'}")
    return path


def find_data_file(*parts: str) -> str:
    """A shipped data file: the source tree first, then ``<prefix>/share/aedist_ros`` of every
    ament prefix and of ``sys.prefix``. Never raises: when the file exists nowhere, the
    source-tree path is returned, so opening it gives a clear FileNotFoundError later."""
    source = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), *parts)
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]
    for cand in [source] + [os.path.join(p, "share", PACKAGE, *parts) for p in prefixes if p]:
        if os.path.isfile(cand):
            return cand
    return source
