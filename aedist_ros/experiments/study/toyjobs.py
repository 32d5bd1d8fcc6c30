"""Tiny job functions that exercise the graph (cache, retries, failures) in tests and in a
quick check of a Ray cluster (``add`` and ``flaky`` need nothing but this package)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping


def add(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """``value = inputs['value'] + sum of the deps' values``; counts its calls in the scratch."""
    marker = Path(ctx.workdir) / "calls" / inputs.get("tag", "add")
    marker.parent.mkdir(parents=True, exist_ok=True)
    with open(marker, "a") as fh:
        fh.write("x")
    return {"value": inputs["value"] + sum(d["value"] for d in deps.values()),
            "deps": sorted(deps)}


def flaky(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Fails on its first ``inputs['fail_times']`` calls (counted in the work dir), then adds."""
    marker = Path(ctx.workdir) / "calls" / inputs["tag"]
    marker.parent.mkdir(parents=True, exist_ok=True)
    calls = len(marker.read_text()) if marker.exists() else 0
    marker.write_text("x" * (calls + 1))
    if calls < inputs["fail_times"]:
        raise RuntimeError(f"planned failure {calls + 1} of {inputs['fail_times']}")
    return {"value": inputs["value"] + sum(d["value"] for d in deps.values())}


def child_cpu(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Starts a child process that burns ``inputs['cpu_s']`` CPU seconds and waits for it."""
    import subprocess
    import sys
    code = ("import time\nt = time.process_time()\n"
            f"while time.process_time() - t < {float(inputs['cpu_s'])!r}:\n    pass\n")
    subprocess.run([sys.executable, "-c", code], check=True)
    return {"value": 0}
