"""Evaluate the incline curriculum's gait-search checkpoints (scripts/tensegrity_curriculum.sh).

Every checkpoint in ``--dir`` is run with :func:`aedist_ros.learn.evaluate.evaluate` (the code
of ``evaluate_policy``), deterministic mean action, 30 s episodes under landing control, reset
seeds 0..N-1, on its own incline and on every incline of ``--inclines`` at or above it; written
to ``<dir>/curriculum.json`` and ``<dir>/curriculum.md`` beside the issue's figures. Usage::

    python scripts/tensegrity_curriculum_eval.py [--dir results/tensegrity_locomotion/curriculum]
        [--episodes 5] [--inclines 15 17.5 20 22 24]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from aedist_ros.learn.checkpoint import load_checkpoint
from aedist_ros.learn.evaluate import evaluate

ENV = "aedist_ros/TensegrityLocomotion-v0"
KWARGS = {"control": "landing", "episode_seconds": 30.0}
#: the issue's figures: incline -> minimum net uphill speed (bar lengths/s)
TARGETS = {20.0: 0.10, 24.0: 0.0}


def rows(directory: Path, inclines, episodes: int) -> list[dict]:
    out = []
    for path in sorted(directory.glob("gait_*.safetensors")):
        st = load_checkpoint(path).state
        own = float(st["task"]["params"]["incline"])
        for inc in sorted({own, *[float(i) for i in inclines if i >= own]}):
            res = evaluate(str(path), ENV, f"tensegrity_incline:incline={inc:g}",
                           env_kwargs=KWARGS, episodes=episodes, seed=0, sampled=False)
            m = res["mean"]
            out.append({"checkpoint": path.name, "searched_on": own, "incline": inc,
                        "init": st.get("init"), "generations": len(st["curve"]) - 1,
                        "search_seconds": st.get("seconds"),
                        "speed_bar_lengths_s": m["speed_bar_lengths_s"],
                        "distance_m": m["distance_m"], "nan": m["nan"],
                        "distances_m": [round(e["distance_m"], 3) for e in res["episodes"]]})
            print(json.dumps(out[-1]), flush=True)
    return out


def _figure(incline: float, speed: float) -> str:
    """The issue's figure at ``incline``: met, or short by how much ('-': none there)."""
    t = TARGETS.get(incline)
    if t is None:
        return "-"
    met = speed > 0 if t == 0 else speed >= t
    want = "net uphill progress" if t == 0 else f">= {t:g}"
    return f"{want}: " + ("met" if met else f"short by {t - speed:.3f}")


def markdown(table: list[dict]) -> str:
    lines = ["| checkpoint | searched on (deg) | incline (deg) | uphill speed (bar lengths/s) "
             "| distance per episode (m) | figure |", "|---|---|---|---|---|---|"]
    for r in table:
        fig = _figure(r["incline"], r["speed_bar_lengths_s"])
        lines.append(f"| {r['checkpoint']} | {r['searched_on']:g} | {r['incline']:g} | "
                     f"{r['speed_bar_lengths_s']:.3f} | "
                     f"{', '.join(f'{d:.2f}' for d in r['distances_m'])} | {fig} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default="results/tensegrity_locomotion/curriculum")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--inclines", type=float, nargs="+", default=[15.0, 17.5, 20.0, 22.0, 24.0])
    args = ap.parse_args()
    d = Path(args.dir)
    table = rows(d, args.inclines, args.episodes)
    (d / "curriculum.json").write_text(json.dumps({"env": ENV, "env_kwargs": KWARGS,
                                                   "episodes": args.episodes,
                                                   "targets": {str(k): v for k, v in
                                                               TARGETS.items()},
                                                   "rows": table}, indent=1) + "\n")
    (d / "curriculum.md").write_text(markdown(table))


if __name__ == "__main__":
    main()
