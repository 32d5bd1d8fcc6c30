"""Checks of output paths that every command-line tool runs before it starts working.

A tool writes into a directory it creates; an existing one only where the tool says so (a
``--resume`` run, a cache, or ``--force``). :func:`output_dir_error` gives the one-line reason
a path cannot be used (or None), so the tool can exit 2 before doing anything.
"""
from __future__ import annotations

import os
from typing import Optional


def output_dir_error(path: str, flag: str = "--out", *, existing_ok: bool = True) -> Optional[str]:
    """Why ``path`` cannot be used as an output directory, or None.

    Not usable: an existing file, a path below a file, a directory that is not writable, or
    (``existing_ok=False``) any existing directory."""
    path = str(path)
    if os.path.exists(path) and not os.path.isdir(path):
        return f"{flag} {path!r} is a file; give a directory"
    if os.path.isdir(path):
        if not existing_ok:
            return f"{flag} {path!r} exists; give a new directory (or --force)"
        if not os.access(path, os.W_OK | os.X_OK):
            return f"{flag} {path!r} is not writable"
        return None
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        return f"{flag} {path!r}: {parent!r} is a file, not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{flag} {path!r}: {parent!r} is not writable"
    return None
