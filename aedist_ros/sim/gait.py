"""Scripted open-loop rolling gait of the 6-bar tensegrity and its speed demo (tensegrity_demo).

How the robot rolls. At rest it stands on a closed cable triangle (three end caps of three
struts, all three pairwise joined by cables). Reeling in one cable of that support triangle pulls
two feet together, the centre of mass leaves the shrunken support triangle and the robot tips
over, landing on the next closed triangle about half a strut length away. Which way it tips is
fixed by the cable: it rolls towards the end of the strut whose axis comes first in the cyclic
order x -> y -> z -> x, and that cap stays on the ground (found by simulation, see
``benchmarks/results/tensegrity.md``). Choosing, on each support triangle, the cable that tips the
robot most nearly forward gives a sequence of six cables after which the robot stands on its
starting triangle again (:data:`PRIMARY_CABLES`): the gait is periodic in six flips.

The open-loop gait plays that sequence with fixed timing: phase k holds its pattern for
``contract_s`` seconds (1.25), then returns every cable to its neutral rest length for
``release_s`` seconds (0.75) while the robot lands: 2 s a flip, 12 s a cycle. The six phase
patterns are images of one 24-value pattern for phase 0 under the robot's symmetries: phase k uses
the symmetry of the icosahedral 6-bar (one of the 24 signed axis permutations that map the robot
onto itself) that takes the phase-0 support triangle and cable onto phase k's, so every flip sees
the same actuation relative to its support triangle.

Two phase-0 patterns are provided:

* :data:`PHASE0_PRIMARY`: reel in the primary cable alone (action -1, all others 0); the
  plain "shrink the support triangle" gait. Level ground: about 0.33 m/s.
* :data:`PHASE0` (default, "tuned"): all 24 cables, found offline by a cross-entropy search over
  the 24 phase-0 values (symmetric six-phase structure and timing kept fixed; 12 iterations of
  16 candidates; objective: mean + 0.5 x worst distance along the heading over 20 s on 0 and 10
  degree inclines, reset seeds 0-2), rounded to two decimals. It reels in the primary cable and
  two others, pays out the support triangle's other edges, and climbs: about 0.40 m/s on level
  ground and 0.36 m/s up 10 degrees (see ``benchmarks/results/tensegrity.md``). It drifts
  sideways by about 30 degrees on level ground (the distance reported is along the heading).

The gait is open loop: it assumes the robot starts on its resting triangle (x0m, y0m, z0m), as
:class:`~aedist_ros.sim.tensegrity.TensegrityEnv` resets it, and that every flip finishes within
one phase.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from aedist_ros.sim.tensegrity import BARS, ENDS, TensegrityEnv, make_task

#: The support-triangle cable reeled in at each of the six phases (flat-ground rolling along +x
#: from the resting triangle (x0m, y0m, z0m)).
PRIMARY_CABLES: tuple[tuple[str, str], ...] = (
    ("x0m", "z0m"), ("x0p", "y1m"), ("y1p", "z1m"), ("x1p", "z1p"), ("x1m", "y0p"), ("y0m", "z0p"))

#: Phase-0 pattern of the plain gait {cable (end, end): action}; unnamed cables get 0.
PHASE0_PRIMARY: dict[tuple[str, str], float] = {("x0m", "z0m"): -1.0}

#: Phase-0 pattern of the tuned gait (cross-entropy search, see the module docstring).
PHASE0: dict[tuple[str, str], float] = {
    ("x0m", "y0m"): -0.28, ("x0m", "y0p"): +0.50, ("x0m", "z0m"): -0.90, ("x0m", "z1m"): +0.43,
    ("x0p", "y1m"): +0.72, ("x0p", "y1p"): -0.68, ("x0p", "z0m"): +0.22, ("x0p", "z1m"): -0.49,
    ("x1m", "y0m"): +0.04, ("x1m", "y0p"): +0.41, ("x1m", "z0p"): +0.23, ("x1m", "z1p"): -0.31,
    ("x1p", "y1m"): +0.19, ("x1p", "y1p"): +0.08, ("x1p", "z0p"): +0.02, ("x1p", "z1p"): -0.12,
    ("y0m", "z0m"): +0.54, ("y0m", "z0p"): +0.90, ("y0p", "z1m"): -0.13, ("y0p", "z1p"): -0.07,
    ("y1m", "z0m"): +0.61, ("y1m", "z0p"): -0.23, ("y1p", "z1m"): +0.41, ("y1p", "z1p"): -0.62,
}

#: Named phase-0 patterns (``--gait`` of the CLI).
GAITS = {"tuned": PHASE0, "primary": PHASE0_PRIMARY}


# -- symmetry of the icosahedral 6-bar -------------------------------------------------------
def canonical_ends(bar_length: float = 1.0) -> dict[str, np.ndarray]:
    """End positions in the canonical frame (struts along x, y, z; pair spacing L/2)."""
    h, d = bar_length / 2, bar_length / 4
    base = {"x0": (1, 0, -1), "x1": (1, 0, 1), "y0": (-1, 1, 0), "y1": (1, 1, 0),
            "z0": (0, -1, 1), "z1": (0, 1, 1)}
    out = {}
    for b in BARS:
        axis = "xyz".index(b[0])
        off = np.zeros(3)
        for k, v in enumerate(base[b]):
            if k != axis:
                off[k] = v * d
        for s, sign in (("m", -1.0), ("p", 1.0)):
            p = off.copy()
            p[axis] = sign * h
            out[b + s] = p
    return out


def canonical_cables() -> list[frozenset]:
    """The 24 cables: each end joined to its four nearest ends on non-parallel struts."""
    pts = canonical_ends()
    dist = {frozenset((a, b)): float(np.linalg.norm(pts[a] - pts[b]))
            for a, b in itertools.combinations(ENDS, 2) if a[0] != b[0]}
    shortest = min(dist.values())
    return sorted((c for c, v in dist.items() if abs(v - shortest) < 1e-9), key=sorted)


def symmetries() -> list[dict[str, str]]:
    """End relabellings induced by the signed axis permutations that map the robot onto itself."""
    pts = canonical_ends()
    key = {tuple(np.round(p, 9)): e for e, p in pts.items()}
    cables = set(canonical_cables())
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            mat = np.zeros((3, 3))
            for i, (j, s) in enumerate(zip(perm, signs)):
                mat[i, j] = s
            try:
                sigma = {e: key[tuple(np.round(mat @ p, 9))] for e, p in pts.items()}
            except KeyError:
                continue
            if {frozenset(sigma[e] for e in c) for c in cables} == cables:
                out.append(sigma)
    return out


def _kept_end(cable: Sequence[str]) -> str:
    """The end that stays on the ground when ``cable`` (on the support triangle) is reeled in."""
    a, b = cable
    nxt = {"x": "y", "y": "z", "z": "x"}
    return a if nxt[a[0]] == b[0] else b


def phase_maps(primary: Sequence[Sequence[str]] = PRIMARY_CABLES) -> list[dict[str, str]]:
    """For each phase k, the symmetry mapping phase 0's cable (and kept end) onto phase k's."""
    syms = symmetries()
    c0 = tuple(primary[0])
    k0 = _kept_end(c0)
    o0 = c0[1] if c0[0] == k0 else c0[0]
    maps = []
    for ck in primary:
        kk = _kept_end(ck)
        ok = ck[1] if ck[0] == kk else ck[0]
        match = [s for s in syms if s[k0] == kk and s[o0] == ok]
        if not match:
            raise ValueError(f"no symmetry maps phase-0 cable {c0} onto {tuple(ck)}")
        maps.append(match[0])
    return maps


def phase_patterns(cable_names: Sequence[str], phase0: Optional[dict] = None,
                   primary: Sequence[Sequence[str]] = PRIMARY_CABLES) -> np.ndarray:
    """The (6, 24) action patterns of the six phases, columns in actuator order.

    ``cable_names`` are the actuator names without ``cable_`` (e.g. ``"x0m_y0m"``).
    """
    phase0 = PHASE0 if phase0 is None else phase0
    index = {frozenset(n.split("_")): i for i, n in enumerate(cable_names)}
    out = np.zeros((len(primary), len(cable_names)))
    for k, sigma in enumerate(phase_maps(primary)):
        for cable, value in phase0.items():
            out[k, index[frozenset(sigma[e] for e in cable)]] = value
    return out


# -- the gait ---------------------------------------------------------------------------------
@dataclass
class OpenLoopGait:
    """Periodic open-loop cable pattern: ``action(step)`` for environment step ``step``.

    Parameters
    ----------
    cable_names:
        Actuator names without the ``cable_`` prefix, actuator order (``env.layout.cables``).
    dt:
        Environment step length (s).
    contract_s:
        Seconds each phase holds its pattern (1.25).
    release_s:
        Seconds of neutral actions after it, while the robot lands (0.75).
    phase0:
        Phase-0 pattern {cable: action} (default :data:`PHASE0`, the tuned gait).
    """

    cable_names: Sequence[str]
    dt: float
    contract_s: float = 1.25
    release_s: float = 0.75
    phase0: Optional[dict] = None
    patterns: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.contract_s <= 0 or self.release_s < 0:
            raise ValueError(f"contract_s must be > 0 and release_s >= 0, got "
                             f"{self.contract_s!r}, {self.release_s!r}")
        self.patterns = phase_patterns(self.cable_names, self.phase0)
        self._nc = max(1, int(round(self.contract_s / self.dt)))
        self._nr = int(round(self.release_s / self.dt))
        self._zero = np.zeros(len(self.cable_names))

    @property
    def period_steps(self) -> int:
        """Environment steps per phase."""
        return self._nc + self._nr

    def action(self, step: int) -> np.ndarray:
        """The action (24,) at environment step ``step`` (0 = first step after reset)."""
        k, r = divmod(int(step), self.period_steps)
        return self.patterns[k % len(self.patterns)] if r < self._nc else self._zero


def gait_speed(incline_deg: float = 0.0, seconds: float = 10.0, seed: int = 0,
               gait: str = "tuned", contract_s: float = 1.25, release_s: float = 0.75,
               env_kwargs: Optional[dict] = None) -> dict:
    """Run the open-loop gait on ``incline_deg`` (uphill along heading 0) for ``seconds``.

    ``gait`` names the phase-0 pattern (:data:`GAITS`: ``"tuned"`` or ``"primary"``);
    ``env_kwargs`` go to :class:`TensegrityEnv` (e.g. another ``model_path``). Returns
    ``incline_deg``, ``seconds``, ``seed``, ``gait``, ``distance_m`` (centre of mass along the
    heading; negative = rolled back downhill), ``lateral_m``, ``speed_mps``,
    ``bar_lengths_per_s`` and ``bar_length_m``.
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds!r}")
    if gait not in GAITS:
        raise ValueError(f"unknown gait {gait!r}; allowed: {', '.join(GAITS)}")
    env = TensegrityEnv(task=make_task(incline_deg, 0.0), seed=seed, horizon=10 ** 9,
                        **dict(env_kwargs or {}))
    try:
        env.reset(seed=seed)
        player = OpenLoopGait(env.layout.cables, env.dt, contract_s=contract_s,
                              release_s=release_s, phase0=GAITS[gait])
        start = env.com()
        n = int(math.ceil(seconds / env.dt - 1e-9))
        for t in range(n):
            env.step(player.action(t))
        end = env.com()
        dist, lateral = float(end[0] - start[0]), float(end[1] - start[1])
        elapsed = n * env.dt
        return {"incline_deg": float(incline_deg), "seconds": elapsed, "seed": int(seed),
                "gait": gait,
                "distance_m": dist, "lateral_m": lateral, "speed_mps": dist / elapsed,
                "bar_lengths_per_s": dist / elapsed / env.bar_length,
                "bar_length_m": env.bar_length}
    finally:
        env.close()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI (``tensegrity_demo``): gait speed on level ground and 10 and 20 degree inclines."""
    parser = argparse.ArgumentParser(
        prog="tensegrity_demo",
        description="Roll the MuJoCo 6-bar tensegrity with the scripted open-loop gait and "
                    "print its speed (table, then one JSON line).")
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="simulated seconds per incline (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="reset-noise seed (default 0)")
    parser.add_argument("--inclines", type=float, nargs="+", default=[0.0, 10.0, 20.0],
                        help="inclines in degrees, uphill along the heading (default 0 10 20)")
    parser.add_argument("--gait", choices=sorted(GAITS), default="tuned",
                        help="phase-0 pattern: tuned (default) or primary (one cable)")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error(f"--seconds must be > 0, got {args.seconds}")
    rows = []
    try:
        for inc in args.inclines:
            rows.append(gait_speed(inc, args.seconds, args.seed, gait=args.gait))
    except ValueError as exc:
        parser.error(str(exc))
    print(f"{'incline (deg)':>13} {'distance (m)':>12} {'speed (m/s)':>11} "
          f"{'bar lengths/s':>13} {'lateral (m)':>11}")
    for r in rows:
        print(f"{r['incline_deg']:13.1f} {r['distance_m']:12.3f} {r['speed_mps']:11.3f} "
              f"{r['bar_lengths_per_s']:13.3f} {r['lateral_m']:11.3f}")
    print(json.dumps({"gait": f"open_loop_{args.gait}", "results": rows}))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
