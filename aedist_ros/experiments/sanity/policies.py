"""The behaviours the sanity checks collect with: uniform random actions, the scripted
tensegrity and Ant gaits, a trained expert.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Optional

import numpy as np

from aedist_ros.sim.base import VectorTaskEnv

PolicyFn = Callable[[np.ndarray, np.random.Generator], np.ndarray]


# --------------------------------------------------------------------------- policies
class UniformPolicy:
    """I.i.d. uniform actions over the action space (``low``/``high`` default to its bounds).

    Parameters
    ----------
    low, high:
        Bounds of the uniform distribution; None takes the action space's (finite) bounds.
    """

    name = "uniform"

    def __init__(self, low: Optional[float] = None, high: Optional[float] = None) -> None:
        self.low, self.high = low, high
        self._lo = self._hi = None

    def reset(self, venv: VectorTaskEnv) -> None:
        """Read the action bounds of ``venv``."""
        space = venv.single_action_space
        lo = np.asarray(space.low, dtype=np.float64) if self.low is None else \
            np.full(venv.act_dim, float(self.low))
        hi = np.asarray(space.high, dtype=np.float64) if self.high is None else \
            np.full(venv.act_dim, float(self.high))
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (lo > hi).any():
            raise ValueError(f"UniformPolicy needs finite bounds with low <= high; got low {lo}, "
                             f"high {hi} (give low= and high= for an unbounded action space)")
        self._lo, self._hi = lo, hi

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, act_dim) for observations (B, obs_dim)."""
        if self._lo is None:
            raise RuntimeError("UniformPolicy.reset(venv) must be called before use "
                               "(collect() does it)")
        return rng.uniform(self._lo, self._hi, size=(obs.shape[0], self._lo.shape[0]))

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "low": self.low, "high": self.high}


class _ScriptedGaitPolicy:
    """What the scripted gaits share: the step counter ``_t`` (``reset`` restarts it) and
    i.i.d. Gaussian action noise of std ``noise`` (checked by the subclass)."""

    def __init__(self, noise: float) -> None:
        self.noise = float(noise)
        self._t = 0

    def _step(self, action: np.ndarray, obs: np.ndarray,
              rng: np.random.Generator) -> np.ndarray:
        """One step for a batch: ``action`` for every row of ``obs``, plus the noise; advances
        the step counter."""
        a = np.tile(action, (obs.shape[0], 1))
        self._t += 1
        if self.noise > 0:
            a = a + self.noise * rng.standard_normal(a.shape)
        return a


class TensegrityGaitPolicy(_ScriptedGaitPolicy):
    """The scripted open-loop rolling gait of :class:`aedist_ros.sim.gait.OpenLoopGait`.

    Every environment of the batch gets the gait's action for the current step (the gait
    assumes each episode starts from the resting pose, as ``TensegrityEnv.reset`` does), plus
    optional i.i.d. Gaussian action noise.

    Parameters
    ----------
    noise:
        Standard deviation of the Gaussian noise added to every action entry (0.0: the pure
        gait; the episodes then differ only by the environments' reset noise).
    contract_s, release_s:
        Gait timing (seconds a phase holds its cable pattern, then neutral actions); the
        defaults are :class:`OpenLoopGait`'s 1.5 s and 1.0 s.
    """

    name = "gait"

    def __init__(self, noise: float = 0.0, contract_s: float = 1.5,
                 release_s: float = 1.0) -> None:
        if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got {noise!r}")
        super().__init__(noise)
        self.contract_s, self.release_s = float(contract_s), float(release_s)
        self._gait = None

    def reset(self, venv: VectorTaskEnv) -> None:
        """Build the gait for ``venv``'s cable layout and step length; restart at step 0."""
        from aedist_ros.sim.gait import OpenLoopGait
        env = venv.envs[0]
        if not hasattr(env, "layout"):
            raise ValueError(f"TensegrityGaitPolicy drives the tensegrity_incline family, got "
                             f"environments of family {env.family!r}")
        self._gait = OpenLoopGait(env.layout.cables, env.dt, contract_s=self.contract_s,
                                  release_s=self.release_s)
        self._t = 0

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, 24) for the current step; advances the gait by one step."""
        if self._gait is None:
            raise RuntimeError("TensegrityGaitPolicy.reset(venv) must be called before use "
                               "(collect() does it)")
        return self._step(self._gait.action(self._t), obs, rng)

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "noise": self.noise, "contract_s": self.contract_s,
                "release_s": self.release_s}


#: Ant legs in actuator order (fl, fr, bl, br): sign that makes a positive hip torque swing the
#: foot towards +x. A leg at azimuth theta moves its foot by r * (-sin theta, cos theta) per
#: radian of counter-clockwise hip rotation, so the x component is positive where sin theta < 0
#: (fr at -45 deg, br at -135 deg) and negative for fl (45 deg) and bl (135 deg).
ANT_HIP_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])


#: Gait phase of each leg (fl, fr, bl, br): a diagonal trot, fl with br and fr with bl.
ANT_LEG_PHASE = np.array([0.0, math.pi, math.pi, 0.0])


class AntGaitPolicy(_ScriptedGaitPolicy):
    """Scripted open-loop trot for the Ant whose travel direction is set by ``direction``.

    At environment step ``t`` (phase ``p = 2 pi t dt / period_s + ANT_LEG_PHASE[leg]``)::

        hip_leg   = hip_amplitude   * ANT_HIP_SIGN[leg] * sin(p)
        ankle_leg = ankle_amplitude * sin(p - direction * phase_offset)

    (normalised torques; then i.i.d. Gaussian noise of std ``noise``). With ``direction = +1``
    the ankle presses the foot down while the hip sweeps it backwards and lifts it while it
    swings forwards, so the feet push the torso towards +x; ``direction = -1`` flips the sign of
    the hip-to-ankle phase offset, the feet push while swinging forwards and the torso travels
    towards -x. The defaults were chosen by a small grid search over period and amplitudes
    (the ant is light and its motors strong: larger torques make it hop out of the healthy
    height range) and give about +0.4 m/s and -0.4 m/s on every reset seed tried; the run
    measures and reports the speeds of the data it actually uses.

    Parameters
    ----------
    direction:
        +1 (forward, +x) or -1 (backward, -x).
    period_s:
        Gait period in seconds (1.5).
    hip_amplitude:
        Hip torque amplitude, normalised units (0.1 = 15 N m).
    ankle_amplitude:
        Ankle torque amplitude, normalised units (0.05 = 7.5 N m).
    phase_offset:
        Magnitude of the hip-to-ankle phase offset in radians (pi / 2).
    noise:
        Standard deviation of the Gaussian action noise (0.02), which makes the episodes differ
        beyond the reset noise, like a stochastic policy.
    """

    name = "ant_gait"

    def __init__(self, direction: int = 1, period_s: float = 1.5, hip_amplitude: float = 0.1,
                 ankle_amplitude: float = 0.05, phase_offset: float = math.pi / 2,
                 noise: float = 0.02) -> None:
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 (forward) or -1 (backward), "
                             f"got {direction!r}")
        for key, val, lo_open in (("period_s", period_s, True), ("hip_amplitude", hip_amplitude,
                                                                 False),
                                  ("ankle_amplitude", ankle_amplitude, False),
                                  ("phase_offset", phase_offset, False), ("noise", noise, False)):
            ok = isinstance(val, (int, float)) and not isinstance(val, bool) and \
                math.isfinite(val) and (val > 0 if lo_open else val >= 0)
            if not ok:
                raise ValueError(f"{key} must be a finite number {'>' if lo_open else '>='} 0, "
                                 f"got {val!r}")
        super().__init__(noise)
        self.direction = int(direction)
        self.period_s = float(period_s)
        self.hip_amplitude = float(hip_amplitude)
        self.ankle_amplitude = float(ankle_amplitude)
        self.phase_offset = float(phase_offset)
        self._dt: Optional[float] = None

    def reset(self, venv: VectorTaskEnv) -> None:
        """Read the step length of ``venv`` (an Ant family) and restart at step 0."""
        if venv.act_dim != 8:
            raise ValueError(f"AntGaitPolicy drives the 8-motor Ant, got an action dimension "
                             f"of {venv.act_dim}")
        self._dt = float(venv.envs[0].dt)
        self._t = 0

    def action(self, step: int) -> np.ndarray:
        """The noise-free action (8,) at environment step ``step``."""
        if self._dt is None:
            raise RuntimeError("AntGaitPolicy.reset(venv) must be called before use")
        p = 2.0 * math.pi * step * self._dt / self.period_s + ANT_LEG_PHASE
        a = np.empty(8)
        a[0::2] = self.hip_amplitude * ANT_HIP_SIGN * np.sin(p)
        a[1::2] = self.ankle_amplitude * np.sin(p - self.direction * self.phase_offset)
        return a

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, 8) for the current step; advances the gait by one step."""
        return self._step(self.action(self._t), obs, rng)

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "direction": self.direction, "period_s": self.period_s,
                "hip_amplitude": self.hip_amplitude, "ankle_amplitude": self.ankle_amplitude,
                "phase_offset": self.phase_offset, "noise": self.noise}


class ExpertPolicy:
    """A :class:`~aedist_ros.learn.policy.GaussianMLPPolicy` (e.g. a cached TRPO expert).

    Parameters
    ----------
    policy:
        The policy; its ``act(obs, generator=rng, deterministic=...)`` gives the actions.
    label:
        Name used in reports.
    deterministic:
        Use the mean action instead of sampling.
    """

    def __init__(self, policy: Any, label: str = "expert", deterministic: bool = False) -> None:
        if not hasattr(policy, "act"):
            raise TypeError(f"policy must have an act(obs, ...) method, got {type(policy)!r}")
        self.policy, self.name, self.deterministic = policy, str(label), bool(deterministic)

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, act_dim) sampled from the policy with ``rng``."""
        return self.policy.act(obs, deterministic=self.deterministic, generator=rng)

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "deterministic": self.deterministic}


def _describe(policy_fn: Any) -> dict:
    if hasattr(policy_fn, "describe"):
        return policy_fn.describe()
    return {"name": getattr(policy_fn, "__name__", type(policy_fn).__name__)}
