"""Learnable rolling for the 6-bar tensegrity: one decision per landing, in the support-face frame.

The host environment of the ``tensegrity_incline`` family is :class:`TensegrityLocomotionEnv`:
the plain :class:`~aedist_ros.sim.tensegrity.TensegrityEnv` plus a ``control`` switch.

``control="cable"`` (default)
    The plain per-step cable policy of :class:`~aedist_ros.sim.tensegrity.TensegrityEnv`,
    unchanged: 24 rest-length actions at 20 Hz, reward = centre-of-mass velocity along the
    heading minus ``0.005 sum(a^2)``. Kept as the option of the AEDist presets (its data are the
    per-step transitions the seed paper scores). ``info["nan"]`` marks a diverged step.

``control="landing"`` (the locomotion presets)
    Why: with white noise on 24 cables at 20 Hz a flip (one support-triangle cable held in for
    about a second) essentially never happens, so no gradient points at rolling (see the
    module docstring of :mod:`aedist_ros.sim.gait`). Here one action is one flip:

    * At every landing the env finds the support face (the closed cable triangle whose three end
      caps are lowest) and the robot's orientation (a Kabsch fit of the 12 end caps to the
      canonical icosahedral 6-bar). Of the three symmetries of the robot that take the resting
      face (x0m, y0m, z0m) onto the support face, it picks the one whose flip points most
      nearly along the heading (uphill for a positive incline): the *support-face frame*. The
      direction one flip travels is measured once per model file (one flip of the scripted
      gait's phase-0 pattern from rest on level ground).
    * The action (50 values in [-1, 1], support-face frame) is a residual on the project's
      scripted gait: cable ``j`` is driven to ``clip(PHASE0[j] + residual_scale * a[j], -1, 1)``
      (``PHASE0`` = :data:`aedist_ros.sim.gait.PHASE0`, the tuned phase-0 pattern) for
      ``contract_s = 1.25 * exp(timing_scale * a[48])`` seconds, then to
      ``clip(residual_scale * a[24 + j], -1, 1)`` (the *release pattern*, neutral at 0) for
      ``release_s = 0.75 * exp(timing_scale * a[49])`` seconds while the robot lands. The zero
      action is therefore the scripted gait with closed-loop face tracking (a flip that fails
      is retried from wherever the robot is, the phase never drifts), and symmetry reduction
      makes every flip the same decision. The release pattern is what lets it hold on steep
      slopes: from 20 degrees the neutral robot rolls back down (18-33 m in 10 s, measured),
      while all cables reeled in (-1) or paid out (+0.5) hold it within 0.2-0.9 m in 10 s at 20
      and 24 degrees. ``release="neutral"`` drops those 24 actions (26 in all).
    * Observation (45 values, support-face frame, ``obs_names``): the heading direction
      (``head_*``), the ground normal (``normal_*``), the centre-of-mass velocity (``vel_*``,
      m/s) and the 12 end caps relative to the centre of mass in the roles of the canonical ends
      (``pos_<end>_*``, m). Gravity is not observed, so the incline is felt through the
      dynamics only (what MAML adapts to).
    * Reward terms (in ``info``, summing to the reward): ``progress``: metres the centre of mass
      moved along the heading during the flip (so the return is the distance travelled, uphill
      for inclines); ``ctrl_cost``: ``-ctrl_cost_weight * sum(a^2)`` over the actions as given
      (weight 0.005: about 0.02 per flip at exploration std 0.3, against about 0.7 m of progress
      per flip, so it does not swamp the signal); ``time_cost``: ``-time_cost_speed * seconds``
      of the flip (``time_cost_speed`` 0.4 m/s, the scripted gait's flat speed). Episodes have a
      fixed length in time, so this shifts every return by the same ``-0.4 * 30`` and leaves the
      optimum alone, but it credits each flip with its own time: without it, a discounted return
      rewards long slow flips (more metres now) over quick ones (more flips later).
    * Episodes last ``episode_seconds`` of simulated time (default 30 s, room for fifteen or
      more flips; the last flip is cut at the limit) or ``horizon`` decisions, whichever comes
      first. A diverged simulation or a non-finite state ends the episode (terminated) with
      ``info["nan"] = True`` and a zero observation.

Environment ids: the family's host (:data:`aedist_ros.sim.FAMILIES`) and
``aedist_ros/TensegrityLocomotion-v0``.
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from gymnasium import spaces

from aedist_ros.sim.base import check_weight, reward_info
from aedist_ros.sim.tensegrity import ENDS, FAMILY, TensegrityEnv
from aedist_ros.sim.tensegrity import HEADING_RANGE, INCLINE_RANGE  # noqa: F401 (records)

#: Control modes (``control=``) and what each means.
CONTROLS = {"cable": "24 cable rest lengths per 50 ms step (plain per-step policy)",
            "landing": "one flip per action: residual on the scripted gait, support-face frame, "
                       "plus contraction and release times"}
#: Release phase of landing mode: a learned pattern (24 more actions) or every cable neutral.
RELEASES = ("pattern", "neutral")
#: Default simulated seconds per episode in landing mode.
EPISODE_SECONDS = 30.0
#: Default cap on decisions per episode in landing mode (30 s at the shortest flip is ~34).
LANDING_HORIZON = 60
#: Scripted gait timing the timing actions scale (s).
BASE_CONTRACT_S, BASE_RELEASE_S = 1.25, 0.75
#: Default scale of the pattern residual and of the log-timing actions.
RESIDUAL_SCALE, TIMING_SCALE = 0.5, 0.8
#: Default time-cost speed of landing mode (m/s; the scripted gait's flat-ground speed).
TIME_COST_SPEED = 0.4
#: Default control-cost weight of landing mode (on the 50 actions as given).
LANDING_CTRL_COST_WEIGHT = 0.5e-2
#: Resting face of the canonical robot (the face phase 0 of the scripted gait starts on).
REST_FACE = ("x0m", "y0m", "z0m")

_TIP_CACHE: dict[str, np.ndarray] = {}


def _geometry(cables):
    """Symmetry tables of the icosahedral 6-bar for actuator order ``cables``."""
    from aedist_ros.sim.gait import canonical_ends, symmetries
    pts = canonical_ends(1.0)
    C = np.array([pts[e] for e in ENDS])
    syms = symmetries()
    index = {frozenset(c.split("_")): i for i, c in enumerate(cables)}
    cab = [tuple(c.split("_")) for c in cables]
    mats, perms = [], []
    for s in syms:
        target = np.array([pts[s[e]] for e in ENDS])
        mats.append(np.linalg.lstsq(C, target, rcond=None)[0].T)   # target_e = M @ C_e
        perms.append(np.array([index[frozenset((s[a], s[b]))] for a, b in cab]))
    end_perm = [np.array([ENDS.index(s[e]) for e in ENDS]) for s in syms]
    faces, face_syms = [], []
    for k, s in enumerate(syms):
        face = frozenset(s[e] for e in REST_FACE)
        if face not in faces:
            faces.append(face)
            face_syms.append([])
        face_syms[faces.index(face)].append(k)
    face_idx = np.array([[ENDS.index(e) for e in sorted(f)] for f in faces])
    return C, np.array(mats), perms, end_perm, face_idx, face_syms


def _kabsch(C: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Rotation R minimising ``|X - C R^T|`` (rows are points, both centred)."""
    u, _, vt = np.linalg.svd(C.T @ X)
    d = 1.0 if np.linalg.det(vt.T @ u.T) > 0 else -1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


class TensegrityLocomotionEnv(TensegrityEnv):
    """:class:`TensegrityEnv` with a ``control`` switch (see the module docstring).

    Extra parameters (all others as :class:`TensegrityEnv`):

    control:
        ``"cable"`` (default, the plain env) or ``"landing"`` (one decision per flip).
    episode_seconds:
        Simulated seconds per episode; None: ``horizon`` steps in cable mode, 30 s in landing
        mode.
    residual_scale, timing_scale:
        Landing mode: scale of the pattern residual (0.5) and of the log-timing actions (0.8).
    time_cost_speed:
        Landing mode: metres charged per second of a flip (0.4; see ``time_cost``).
    release:
        Landing mode: ``"pattern"`` (default, a learned release pattern) or ``"neutral"``.
    ctrl_cost_weight:
        Cable mode: as :class:`TensegrityEnv` (0.005 on 24 actions per 50 ms step); landing
        mode: weight on the actions of one flip (default 0.005).
    horizon:
        Cable mode: steps per episode; landing mode: at most this many decisions (60).
    """

    def __init__(self, family: Optional[str] = FAMILY, task=None, control: str = "cable",
                 episode_seconds: Optional[float] = None,
                 residual_scale: float = RESIDUAL_SCALE, timing_scale: float = TIMING_SCALE,
                 time_cost_speed: float = TIME_COST_SPEED, release: str = "pattern",
                 **kwargs: Any) -> None:
        if control not in CONTROLS:
            raise ValueError(f"unknown tensegrity control {control!r}; allowed: "
                             + "; ".join(f"{k} ({v})" for k, v in CONTROLS.items()))
        if episode_seconds is not None and not (
                isinstance(episode_seconds, (int, float)) and math.isfinite(episode_seconds)
                and episode_seconds > 0):
            raise ValueError(f"episode_seconds must be a positive number or None, "
                             f"got {episode_seconds!r}")
        if release not in RELEASES:
            raise ValueError(f"unknown release {release!r}; allowed: {', '.join(RELEASES)}")
        self.control = control
        self.release = release
        self.residual_scale = check_weight("residual_scale", residual_scale)
        self.timing_scale = check_weight("timing_scale", timing_scale)
        self.time_cost_speed = check_weight("time_cost_speed", time_cost_speed)
        if control == "landing":
            kwargs.setdefault("ctrl_cost_weight", LANDING_CTRL_COST_WEIGHT)
            kwargs.setdefault("horizon", LANDING_HORIZON)
        super().__init__(family=family, task=task, **kwargs)
        if control == "cable":
            self.episode_seconds = episode_seconds
            if episode_seconds is not None:
                self.horizon = max(1, int(round(episode_seconds / self.dt)))
            return
        self.episode_seconds = float(EPISODE_SECONDS if episode_seconds is None
                                     else episode_seconds)
        self._decisions = self.horizon
        (self._C, self._S, self._perm, self._end_perm, self._face_idx,
         self._face_syms) = _geometry(self.layout.cables)
        self._C = self._C * self.bar_length
        from aedist_ros.sim.gait import PHASE0
        idx = {frozenset(c.split("_")): i for i, c in enumerate(self.layout.cables)}
        self._phase0 = np.zeros(24)
        for cable, v in PHASE0.items():
            self._phase0[idx[frozenset(cable)]] = v
        self._tip = self._tip_direction()
        cab = [f"pos_{e}_{a}" for e in ENDS for a in "xyz"]
        self.obs_names = tuple([f"head_{a}" for a in "xyz"] + [f"normal_{a}" for a in "xyz"]
                               + [f"vel_{a}" for a in "xyz"] + cab)
        names = [f"residual_{c}" for c in self.layout.cables]
        if release == "pattern":
            names += [f"release_{c}" for c in self.layout.cables]
        self.action_names = tuple(names + ["log_contract", "log_release"])
        self._na = len(self.action_names)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._na,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(45,), dtype=np.float64)
        self._neutral = np.zeros(24)
        self._sym = 0
        self._M = np.eye(3)
        #: landing mode: called after every physics control tick inside a decision (an
        #: observer, e.g. a renderer taking frames at equal times); None: nothing
        self.on_tick = None

    # -- landing-mode geometry -----------------------------------------------------------------
    def _tip_direction(self) -> np.ndarray:
        """Canonical-frame direction one phase-0 flip travels (measured once per model)."""
        key = str(self.model_path.resolve())
        if key not in _TIP_CACHE:
            env = TensegrityEnv(model_path=self.model_path, seed=0, reset_noise_scale=0.0,
                                horizon=10 ** 6)
            try:
                env.reset(seed=0)
                X = env.end_positions()
                R = _kabsch(self._C, X - X.mean(0))
                c0 = env.com()
                n_c = int(round(BASE_CONTRACT_S / env.dt))
                n_r = int(round(BASE_RELEASE_S / env.dt))
                for t in range(n_c + n_r):
                    env.step(self._phase0 if t < n_c else np.zeros(24))
                d = env.com() - c0
                d[2] = 0.0
                _TIP_CACHE[key] = R.T @ (d / np.linalg.norm(d))
            finally:
                env.close()
        return _TIP_CACHE[key]

    def _frame(self) -> None:
        """Find the support face and the support-face frame of the current state."""
        X = self._data.sensordata[self._pi].reshape(12, 3)
        face = int(np.argmin(X[self._face_idx, 2].sum(1)))
        R = _kabsch(self._C, X - X.mean(0))
        h = self._heading
        hx = np.array([math.cos(h), math.sin(h), 0.0])
        best, best_k = -math.inf, 0
        for k in self._face_syms[face]:
            f = float(hx @ (R @ (self._S[k] @ self._tip)))
            if f > best:
                best, best_k = f, k
        self._sym = best_k
        self._M = (R @ self._S[best_k]).T   # world -> support-face frame
        self._hx = hx

    def _landing_obs(self) -> np.ndarray:
        self._frame()
        M = self._M
        X = self._data.sensordata[self._pi].reshape(12, 3)
        com = X.mean(0)
        rel = (X[self._end_perm[self._sym]] - com) @ M.T
        obs = np.concatenate([M @ self._hx, M[:, 2], M @ self._means[1], rel.ravel()])
        return obs

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        obs, info = super().reset(seed=seed, options=options)
        if self.control == "cable":
            return obs, info
        self._sim_t = 0.0
        self._n_dec = 0
        return self._landing_obs(), info

    def step(self, action: Any):
        if self.control == "cable":
            obs, reward, term, trunc, info = super().step(action)
            info["nan"] = bool(term)
            return obs, reward, term, trunc, info
        if self._t < 0:
            raise RuntimeError("TensegrityEnv.step() called before reset(); call reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self._na,):
            raise ValueError(f"action must have shape ({self._na},) in landing control with "
                             f"release={self.release!r}, got {a.shape}")
        self.check_action(a)
        cost = self.ctrl_cost_weight * float(np.dot(a, a))
        ac = np.clip(a, -1.0, 1.0)
        perm = self._perm[self._sym]
        act = np.empty(24)
        act[perm] = np.clip(self._phase0 + self.residual_scale * ac[:24], -1.0, 1.0)
        hold = self._neutral
        if self.release == "pattern":
            hold = np.empty(24)
            hold[perm] = np.clip(self.residual_scale * ac[24:48], -1.0, 1.0)
        contract = BASE_CONTRACT_S * math.exp(self.timing_scale * ac[-2])
        release = BASE_RELEASE_S * math.exp(self.timing_scale * ac[-1])
        n_c = max(1, int(round(contract / self.dt)))
        n_r = int(round(release / self.dt))
        left = int(round((self.episode_seconds - self._sim_t) / self.dt))
        x0 = self.com_forward()
        nan = False
        ticks = 0
        for t in range(min(n_c + n_r, max(1, left))):
            _, _, div, _, _ = super().step(act if t < n_c else hold)
            ticks += 1
            if self.on_tick is not None:
                self.on_tick()
            if div:
                nan = True
                break
        self._sim_t += ticks * self.dt
        self._n_dec += 1
        progress = self.com_forward() - x0
        if nan or not math.isfinite(progress):
            nan, progress = True, 0.0
            obs = np.zeros(45)
        else:
            obs = self._landing_obs()
            if not np.isfinite(obs).all():
                nan, obs = True, np.zeros(45)
        reward, info = reward_info({"progress": progress, "ctrl_cost": -cost,
                                    "time_cost": -self.time_cost_speed * ticks * self.dt})
        info.update(nan=nan, sim_time=self._sim_t, contract_s=contract, release_s=release)
        if nan:
            info["sim_diverged"] = True
        trunc = (self._sim_t >= self.episode_seconds - 1e-9) or self._n_dec >= self._decisions
        return obs, reward, nan, bool(trunc and not nan), info

    def sim_time(self) -> float:
        """Simulated seconds since the reset (both modes)."""
        if self.control == "landing":
            return self._sim_t
        return max(0, self._t) * self.dt
