"""What an earlier reproduce run left in ``--out`` to resume (``--resume``): its report, if it
was made with the same configuration and checkpoints, and which of its parts finished.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

from aedist_ros.experiments.reproduce.presets import (REPORT_FORMAT, ReproduceConfig,
                                                      ReproduceConfigError, _jsonable)


def previous_report(out: Union[str, Path], config: ReproduceConfig,
                    checkpoints: Sequence[str] = (),
                    tensegrity_checkpoints: Sequence[str] = (),
                    digests: Optional[Mapping[str, list]] = None) -> Optional[dict]:
    """The report.json an earlier run left in ``out`` when it may be resumed with
    ``config`` (None when there is none). It must come from the same preset content (every key
    but ``parts``) and the same checkpoints; otherwise :class:`ReproduceConfigError` says what
    differs (a finished part of another configuration is never passed off as this one's).
    ``digests``: :func:`checkpoint_digests` of the checkpoints when already computed."""
    path = Path(out) / "report.json"
    if not path.is_file():
        return None
    try:
        prev = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReproduceConfigError(f"cannot resume: {str(path)!r} is not a readable report "
                                   f"({exc}); use a fresh --out or drop --resume") from None
    if not isinstance(prev, dict) or prev.get("format") != REPORT_FORMAT:
        raise ReproduceConfigError(f"cannot resume: {str(path)!r} is not a {REPORT_FORMAT} "
                                   f"report")
    old = {k: v for k, v in (prev.get("config") or {}).items() if k != "parts"}
    new = {k: v for k, v in _jsonable(config.to_dict()).items() if k != "parts"}
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if digests is None:
        digests = checkpoint_digests(checkpoints, tensegrity_checkpoints)
    then = prev.get("checkpoint_digests") or {}
    for flag, key, paths in (("--checkpoint", "checkpoints", checkpoints),
                             ("--tensegrity-checkpoint", "tensegrity_checkpoints",
                              tensegrity_checkpoints)):
        if prev.get(key) != list(paths) or then.get(key) != digests[key]:
            diff.append(f"{flag} (paths or file contents)")
    if diff:
        raise ReproduceConfigError(f"cannot resume from {str(path)!r}: it was written with a "
                                   f"different {', '.join(diff)}; use a fresh --out or drop "
                                   f"--resume")
    return prev


def file_digests(paths: Sequence[str]) -> list:
    """sha256 of each file (checkpoints may be rewritten while a long run goes on)."""
    import hashlib
    out = []
    for p in paths:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        out.append(h.hexdigest())
    return out


def checkpoint_digests(checkpoints: Sequence[str],
                       tensegrity_checkpoints: Sequence[str]) -> dict:
    """The ``checkpoint_digests`` entry of a report."""
    return {"checkpoints": file_digests(checkpoints),
            "tensegrity_checkpoints": file_digests(tensegrity_checkpoints)}


def finished_part(sec: Any) -> bool:
    """Whether a report section holds a finished part (not skipped, no error)."""
    return isinstance(sec, Mapping) and not sec.get("skipped") and "error" not in sec
