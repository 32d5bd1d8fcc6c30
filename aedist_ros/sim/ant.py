"""The project's Ant-class quadruped (``mjcf/ant.xml``) and the three MAML Ant task families.

Families (parameters; the distribution MAML's ``sample_tasks`` draws from, configurable in
``params/tasks/ant.yaml``):

* ``ant_direction``: ``direction`` in {-1, +1} (drawn uniformly). Reward
  ``forward + ctrl_cost + contact_cost + survive`` with ``forward = direction * v_x``.
* ``ant_velocity``: ``velocity`` (target forward speed, m/s) in [0, 3], drawn from U(0, 3).
  Reward ``velocity_error + velocity_bonus + ctrl_cost + contact_cost + survive`` with
  ``velocity_error = -|v_x - velocity|`` and ``velocity_bonus = 1.0``.
* ``ant_goal``: ``goal`` (x, y target of the torso, m) in [-3, 3]^2, drawn from U(-3, 3)^2.
  Reward ``goal_distance + goal_bonus + ctrl_cost + contact_cost + survive`` with
  ``goal_distance = -(|x - g_x| + |y - g_y|)`` (L1) and ``goal_bonus = 4.0``.

Shared terms (as in cbfinn/maml_rl; the reference notes' ``maml-rl.md``):

* ``v_x`` is the torso's mean forward velocity over the environment step,
  ``(x_after - x_before) / dt`` with ``dt = frame_skip * timestep`` (0.05 s by default).
* ``ctrl_cost = -ctrl_cost_weight * sum((a / action_scale)^2)`` with weight 0.5e-2. The
  motor receives ``a / action_scale`` (MuJoCo clamps it to [-1, 1]; torque = 150 N m times
  that, the motor gear), so the action space is ``[-action_scale, action_scale]``. With the
  default ``action_scale = 1`` the action is the normalised control (Gymnasium's convention).
  ``action_scale = 150`` (:data:`REFERENCE_ACTION_SCALE`) makes the action a torque in N m,
  range +-150, as in cbfinn/maml_rl (rllab's ant.xml: gear 1, ctrlrange +-150). The cost per
  unit of torque is the same either way, but the *exploration* is not: a Gaussian policy with
  initial std 1.0 explores with +-1 N m torques in the reference convention and +-150 N m in the
  normalised one, where random-action episodes end after ~50 steps because the light ant jumps
  above the 1.0 m healthy limit. The MAML and expert Ant presets therefore use 150 (and
  ``frame_skip = 2``, the reference's 0.02 s control step). The cost is taken on the action as
  given (like the reference).
* ``contact_cost = -contact_cost_weight * sum(clip(cfrc_ext, -1, 1)^2)`` with weight 0.5e-3, over
  the external (contact) wrenches of every body but the world. ``mj_step`` leaves ``cfrc_ext``
  empty, so the env runs ``mj_rnePostConstraint`` once per environment step (after the last
  substep, as Gymnasium's MuJoCo envs do).
* ``survive = 0.05`` each step.

Every term is returned in ``info`` as :func:`aedist_ros.sim.base.reward_info` lays it out
(``info["reward_terms"]`` and ``info["reward_<term>"]``; the step path builds that dict directly,
with the same keys, order and float values); costs are stored as their (negative) contribution,
so the terms sum to the reward exactly.

Episodes terminate when the torso height leaves ``HEALTHY_Z_RANGE = [0.2, 1.0]`` m (the classic
Ant bound: above 1.0 m the ant has jumped off the ground; below 0.2 m the 0.25 m torso sphere
would be inside the floor, which only a broken simulation or a floorless model reaches; the ant
stands at about 0.36 m with zero torque and, as in the classic Ant, one lying on its back rests
on its sphere and does not terminate). ``truncated`` is True from step ``horizon`` on (200 by
default, MAML's Ant horizon).

Observation (``obs_names``, float64), 29 dimensions by default:

====== ================================= ====================================================
index  names                             meaning
====== ================================= ====================================================
0-2    torso_x, torso_y, torso_z         torso position in the world frame (m); x, y are needed
                                         by ``ant_goal``, z by the termination rule
3-6    torso_qw .. torso_qz              torso orientation quaternion (w, x, y, z)
7-14   hip_fl, ankle_fl, ... ankle_br    the 8 joint angles (rad), actuator order
15-17  torso_vx, torso_vy, torso_vz      torso linear velocity, world frame (m/s)
18-20  torso_wx, torso_wy, torso_wz      torso angular velocity, torso frame (rad/s)
21-28  hip_fl_vel ... ankle_br_vel       the 8 joint velocities (rad/s)
29-82  cfrc_<body>_<c>                   only with ``contact_forces_in_obs=True``: the clipped
                                         contact wrench (the one the contact cost uses) of each
                                         of the 9 bodies, c in (tx, ty, tz, fx, fy, fz); 83 dims
====== ================================= ====================================================

Action (``action_names``, 8 dims in [-1, 1]): normalised torques of hip_fl, ankle_fl, hip_fr,
ankle_fr, hip_bl, ankle_bl, hip_br, ankle_br.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import mujoco
import numpy as np
from gymnasium import spaces

from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.resources import find_data_file
from aedist_ros.sim.base import (check_positive_int, check_range, check_weight,
                                 family_config_arg, load_family_yaml, Task, TaskEnv)
from aedist_ros.sim.physics import MJCFError, Physics

# -- constants (hyperparameters of the task families) ----------------------------------------
#: Default ``action_scale``: the action is the normalised motor control (torque = 150 N m * a).
ACTION_SCALE = 1.0
#: ``action_scale`` of cbfinn/maml_rl's Ant: actions are torques in N m, range +-150.
REFERENCE_ACTION_SCALE = 150.0
#: Default control-cost weight (cbfinn/maml_rl: 0.5e-2).
CTRL_COST_WEIGHT = 0.5e-2
#: Default contact-cost weight (cbfinn/maml_rl: 0.5e-3).
CONTACT_COST_WEIGHT = 0.5e-3
#: Contact wrenches are clipped to [-CONTACT_CLIP, CONTACT_CLIP] before squaring.
CONTACT_CLIP = 1.0
#: Reward for staying alive, every step (all families).
SURVIVE_REWARD = 0.05
#: Constant added by ``ant_velocity`` (so a perfect tracker earns about +1 a step).
VELOCITY_BONUS = 1.0
#: Constant added by ``ant_goal``.
GOAL_BONUS = 4.0
#: The episode terminates when the torso height (m) leaves this closed interval.
HEALTHY_Z_RANGE = (0.2, 1.0)
#: Reset noise: qpos += U(-s, s) (quaternion renormalised), qvel = s * N(0, 1).
RESET_NOISE_SCALE = 0.1

#: Allowed task parameter ranges (the MAML Ant task spaces).
DIRECTIONS = (-1.0, 1.0)
VELOCITY_RANGE = (0.0, 3.0)
GOAL_RANGE = (-3.0, 3.0)

FAMILIES = ("ant_direction", "ant_velocity", "ant_goal")
LEGS = ("fl", "fr", "bl", "br")
JOINTS = tuple(f"{kind}_{leg}" for leg in LEGS for kind in ("hip", "ankle"))
ROOT_JOINT = "root"
TORSO_BODY = "torso"

#: Default task distributions (used when ``params/tasks/ant.yaml`` cannot be found).
DEFAULT_FAMILY_CONFIG: dict[str, dict[str, Any]] = {
    "ant_direction": {"directions": [-1.0, 1.0]},
    "ant_velocity": {"velocity": [0.0, 3.0]},
    "ant_goal": {"goal_x": [-3.0, 3.0], "goal_y": [-3.0, 3.0]},
}


# -- data files ------------------------------------------------------------------------------
#: Default MJCF model of the ant.
DEFAULT_MODEL_PATH = Path(find_data_file("mjcf", "ant.xml"))
#: Default task-distribution file.
DEFAULT_CONFIG_PATH = Path(find_data_file("params", "tasks", "ant.yaml"))


# -- task parameters -------------------------------------------------------------------------
def _check_direction(value: Any, name: str = "direction") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if v not in DIRECTIONS:
        raise ValueError(f"{name} must be -1 or +1, got {value!r}")
    return v


def _check_params(task: Task, expected: Sequence[str]) -> dict[str, Any]:
    p = task.p
    if set(p) != set(expected):
        raise ValueError(f"task family {task.family!r} takes exactly the parameters "
                         f"{list(expected)}, got {sorted(p)}")
    return p


def check_goal(value: Any) -> tuple[float, float]:
    """Validate an ``ant_goal`` goal: an (x, y) pair in [-3, 3]^2 (m)."""
    lo, hi = GOAL_RANGE
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"goal must be an (x, y) pair in [{lo:g}, {hi:g}]^2, got {value!r}")
    return (check_range("goal[0] (x)", value[0], lo, hi),
            check_range("goal[1] (y)", value[1], lo, hi))


# -- task distribution config ----------------------------------------------------------------
def _pair(family: str, key: str, value: Any, low: float, high: float) -> list[float]:
    where = f"{family}.{key}"
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"{where} must be a [low, high] pair within [{low:g}, {high:g}], "
                         f"got {value!r}")
    lo = check_range(f"{where}[0]", value[0], low, high)
    hi = check_range(f"{where}[1]", value[1], low, high)
    if lo > hi:
        raise ValueError(f"{where} must be [low, high] with low <= high, got {value!r}")
    return [lo, hi]


def validate_family_config(config: Any) -> dict[str, dict[str, Any]]:
    """Validate a task-distribution mapping; return it completed with the defaults.

    Allowed keys: ``ant_direction.directions`` (non-empty list of -1/+1, drawn uniformly),
    ``ant_velocity.velocity`` ([low, high] within [0, 3], U(low, high)),
    ``ant_goal.goal_x`` / ``ant_goal.goal_y`` ([low, high] within [-3, 3], U(low, high) each).
    Missing families or keys take the defaults; unknown ones raise ValueError.
    """
    if config is None:
        config = {}
    if not isinstance(config, Mapping):
        raise ValueError(f"the Ant task config must be a mapping of family -> settings, "
                         f"got {type(config).__name__}")
    unknown = sorted(set(map(str, config)) - set(FAMILIES))
    if unknown:
        raise ValueError(f"unknown Ant task families {unknown} in config; allowed: "
                         f"{', '.join(FAMILIES)}")
    out: dict[str, dict[str, Any]] = {}
    for family in FAMILIES:
        section = config.get(family) or {}
        if not isinstance(section, Mapping):
            raise ValueError(f"config section {family!r} must be a mapping, "
                             f"got {type(section).__name__}")
        allowed = set(DEFAULT_FAMILY_CONFIG[family])
        bad = sorted(set(map(str, section)) - allowed)
        if bad:
            raise ValueError(f"unknown keys {bad} in config section {family!r}; allowed: "
                             f"{', '.join(sorted(allowed))}")
        merged = {**DEFAULT_FAMILY_CONFIG[family], **section}
        if family == "ant_direction":
            dirs = merged["directions"]
            if not isinstance(dirs, (list, tuple)) or not dirs:
                raise ValueError(f"ant_direction.directions must be a non-empty list of -1/+1, "
                                 f"got {dirs!r}")
            out[family] = {"directions": [_check_direction(d, "ant_direction.directions")
                                          for d in dirs]}
        elif family == "ant_velocity":
            out[family] = {"velocity": _pair(family, "velocity", merged["velocity"],
                                             *VELOCITY_RANGE)}
        else:
            out[family] = {k: _pair(family, k, merged[k], *GOAL_RANGE)
                           for k in ("goal_x", "goal_y")}
    return out


def load_family_config(path: Optional[str | os.PathLike] = None) -> dict[str, dict[str, Any]]:
    """Read and validate the Ant task distributions from YAML (``yaml.safe_load``).

    ``path=None`` reads the shipped ``params/tasks/ant.yaml`` (or uses
    :data:`DEFAULT_FAMILY_CONFIG` when the file is not installed). A missing explicit path raises
    FileNotFoundError; bad YAML, unknown keys or out-of-range values raise ValueError.
    """
    return load_family_yaml(path, DEFAULT_CONFIG_PATH, DEFAULT_FAMILY_CONFIG,
                            validate_family_config, "Ant task config")


#: The task distributions in force (from ``params/tasks/ant.yaml``).
family_config: dict[str, dict[str, Any]] = load_family_config()


# -- reward terms (each returns a plain float) -----------------------------------------------
def forward_reward(direction: float, v_x: float) -> float:
    """``ant_direction`` progress term: ``direction * v_x``."""
    return direction * v_x


def velocity_error(v_x: float, v_goal: float) -> float:
    """``ant_velocity`` tracking term: ``-|v_x - v_goal|``."""
    return -abs(v_x - v_goal)


def goal_distance(x: float, y: float, goal_x: float, goal_y: float) -> float:
    """``ant_goal`` term: minus the L1 distance of the torso (x, y) to the goal."""
    return -(abs(x - goal_x) + abs(y - goal_y))


# Sums of squares use MuJoCo's mju_dot rather than numpy's BLAS-backed dot: right after mj_step
# the first OpenBLAS call costs several microseconds (more than the rest of the step's Python
# work together), mju_dot well under one. The clip is numpy's clip ufunc (np.clip's Python
# wrapper adds about 2 us), with a public fallback.
_mju_dot, _mju_copy = mujoco.mju_dot, mujoco.mju_copy
_mj_step, _mj_rnePostConstraint = mujoco.mj_step, mujoco.mj_rnePostConstraint
_mj_getState = mujoco.mj_getState
_F64 = np.dtype(np.float64)
_multiply = np.multiply
_clip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None) or np.clip
# the contact clip bounds as 0-d float64 arrays: the clip ufunc then skips converting two
# Python floats every call (about 0.5 us); the result is the same float64 clip
_CLIP_LO = np.array(-CONTACT_CLIP, dtype=np.float64)
_CLIP_HI = np.array(CONTACT_CLIP, dtype=np.float64)


def ctrl_cost(action: np.ndarray, weight: float, scale: float = ACTION_SCALE) -> float:
    """Control cost (positive): ``weight * sum((action / scale)^2)`` for a 1-d action."""
    return weight * _mju_dot(action, action) / (scale * scale)


def contact_cost(cfrc_ext: np.ndarray, weight: float, out: Optional[np.ndarray] = None,
                 clip: float = CONTACT_CLIP) -> float:
    """Contact cost (positive): ``weight * sum(clip(cfrc_ext, -clip, clip)^2)``.

    ``out`` (float64, same shape, C-contiguous) receives the clipped wrenches, which saves an
    allocation.
    """
    flat = _clip(cfrc_ext, -clip, clip, out=out)
    if flat.ndim != 1:
        flat = flat.reshape(-1)
    return weight * _mju_dot(flat, flat)


def survive_reward() -> float:
    """Alive bonus, every step."""
    return SURVIVE_REWARD


# -- environment -----------------------------------------------------------------------------
_DIRECTION, _VELOCITY, _GOAL = 0, 1, 2
_FAMILY_CODE = {"ant_direction": _DIRECTION, "ant_velocity": _VELOCITY, "ant_goal": _GOAL}
#: info keys ``reward_<term>`` of each family's terms, in :meth:`AntEnv.step`'s order
_INFO_KEYS = {code: tuple(f"reward_{t}" for t in (*head, "ctrl_cost", "contact_cost", "survive"))
              for code, head in ((_DIRECTION, ("forward",)),
                                 (_VELOCITY, ("velocity_error", "velocity_bonus")),
                                 (_GOAL, ("goal_distance", "goal_bonus")))}


class AntEnv(TaskEnv):
    """The Ant quadruped hosting ``ant_direction``, ``ant_velocity`` and ``ant_goal``.

    Parameters
    ----------
    family:
        Task family, one of :data:`FAMILIES`. When ``task`` is given its family takes precedence.
    task:
        Initial task (a :class:`Task` of one of the families); None uses the family's default
        (a draw from the distribution with a fixed seed).
    horizon:
        Episode length in environment steps; ``truncated`` is True from step ``horizon`` on
        (200, MAML's Ant horizon).
    frame_skip:
        MuJoCo integrator steps per environment step (5; with the 0.01 s timestep one action
        lasts 0.05 s).
    ctrl_cost_weight:
        Weight of the control cost ``sum(a^2)`` (0.5e-2).
    contact_cost_weight:
        Weight of the contact cost ``sum(clip(cfrc_ext, -1, 1)^2)`` (0.5e-3).
    model_path:
        MJCF file (None: the shipped ``mjcf/ant.xml``). It must define the free joint ``root`` of
        body ``torso``, hinges ``hip_<leg>``/``ankle_<leg>`` for legs fl, fr, bl, br and 8
        actuators. A missing file raises FileNotFoundError, a malformed one
        :class:`~aedist_ros.sim.physics.MJCFError`.
    render_mode:
        None or ``"rgb_array"`` (needs an OpenGL backend, e.g. ``MUJOCO_GL=egl``).
    seed:
        Seeds the reset-noise generator and the task sampler (None: OS entropy). ``reset(seed=)``
        reseeds the reset noise only.
    contact_forces_in_obs:
        Append the 9 bodies' clipped contact wrenches (54 dims) to the observation.
    task_config:
        Task distributions: a mapping like :func:`load_family_config`'s result or a YAML path;
        None uses the module's :data:`family_config`.
    action_scale:
        Units of the action: the motors receive ``action / action_scale`` (clamped to [-1, 1])
        and the action space is ``[-action_scale, action_scale]`` (1.0: normalised control;
        150.0 = :data:`REFERENCE_ACTION_SCALE`: torques in N m as in cbfinn/maml_rl, whose
        exploration noise is then 150 times smaller in torque; see the module docstring).
    """

    families = FAMILIES
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, family: Optional[str] = "ant_direction", task: Optional[Task] = None,
                 horizon: int = 200, frame_skip: int = 5,
                 ctrl_cost_weight: float = CTRL_COST_WEIGHT,
                 contact_cost_weight: float = CONTACT_COST_WEIGHT,
                 model_path: Optional[str | os.PathLike] = None,
                 render_mode: Optional[str] = None, seed: Optional[int] = None,
                 contact_forces_in_obs: bool = False,
                 task_config: Optional[Mapping[str, Any] | str | os.PathLike] = None,
                 action_scale: float = ACTION_SCALE) -> None:
        check_positive_int("horizon", horizon)
        check_positive_int("frame_skip", frame_skip)
        if isinstance(action_scale, bool) or not isinstance(action_scale, (int, float)) \
                or not math.isfinite(action_scale) or action_scale <= 0:
            raise ValueError(f"action_scale must be a positive finite number (1.0: normalised "
                             f"control, {REFERENCE_ACTION_SCALE:g}: torques in N m), got "
                             f"{action_scale!r}")
        self.action_scale = float(action_scale)
        self._inv_scale = 1.0 / self.action_scale
        # the same factor as a 0-d float64 array (the ufunc then converts no Python float)
        self._inv_scale_arr = None if self._inv_scale == 1.0 else \
            np.array(self._inv_scale, dtype=np.float64)
        self._scale2 = self.action_scale * self.action_scale
        self.ctrl_cost_weight = check_weight("ctrl_cost_weight", ctrl_cost_weight)
        self.contact_cost_weight = check_weight("contact_cost_weight", contact_cost_weight)
        self.check_render_mode(render_mode)
        self.task_config = family_config_arg(task_config, validate_family_config,
                                             load_family_config, family_config)
        make_rng(seed)  # validates the seed (non-negative integer or None)
        seeds = spawn_seeds(seed, 2)  # independent streams: reset noise, task sampling
        self.horizon = int(horizon)
        self.frame_skip = int(frame_skip)
        self.render_mode = render_mode
        self.contact_forces_in_obs = bool(contact_forces_in_obs)

        # physics and cached views / indices (no name lookups on the step path)
        self.model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
        self.physics = Physics.from_xml_path(self.model_path)
        self._setup_indices()
        self.dt = self.physics.timestep * self.frame_skip  # seconds per environment step
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.dt))}
        self._renderer = None

        super().__init__(family=family, task=task)
        self._task_rng = make_rng(seeds[1])
        self.np_random = make_rng(seeds[0])  # gymnasium's Env.np_random (reset noise)
        self._t = -1  # -1: not reset yet

    # -- set-up ------------------------------------------------------------------------------
    def _setup_indices(self) -> None:
        ph = self.physics
        m = ph.model
        try:
            root = ph.id("joint", ROOT_JOINT)
            torso = ph.id("body", TORSO_BODY)
            joints = [ph.id("joint", j) for j in JOINTS]
        except KeyError as exc:
            raise MJCFError(f"Ant model {self.model_path} lacks a required element ({exc}); "
                            f"it needs body {TORSO_BODY!r} with free joint {ROOT_JOINT!r} and "
                            f"hinges {', '.join(JOINTS)}") from None
        if int(m.jnt_type[root]) != int(mujoco.mjtJoint.mjJNT_FREE) or \
                int(m.jnt_bodyid[root]) != torso:
            raise MJCFError(f"joint {ROOT_JOINT!r} must be the free joint of body "
                            f"{TORSO_BODY!r} in {self.model_path}")
        if m.nu < 1:
            raise MJCFError(f"Ant model {self.model_path} has no actuators")
        qa = int(m.jnt_qposadr[root])
        va = int(m.jnt_dofadr[root])
        qpos_idx = list(range(qa, qa + 7)) + [int(m.jnt_qposadr[j]) for j in joints]
        qvel_idx = list(range(va, va + 6)) + [int(m.jnt_dofadr[j]) for j in joints]
        self._ix, self._iy, self._iz = qa, qa + 1, qa + 2
        self._iquat = slice(qa + 3, qa + 7)
        # fast path: the observation is simply [qpos, qvel] when the model is laid out like ours
        self._obs_identity = (qpos_idx == list(range(m.nq)) and qvel_idx == list(range(m.nv)))
        self._qpos_idx = np.asarray(qpos_idx, dtype=np.intp)
        self._qvel_idx = np.asarray(qvel_idx, dtype=np.intp)

        d = ph.data
        self._model, self._data = m, d
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl  # views, valid for d's life
        # contact wrenches of every body but the world, flat (cfrc_ext rows are contiguous)
        self._cfrc = d.cfrc_ext[1:].reshape(-1)
        n_state = m.nq + m.nv
        # the observation is built in this buffer and copied once per step: on the fast path
        # (model laid out like ours) its head [qpos, qvel] comes from one mj_getState call and
        # its tail is the clipped-wrench buffer itself (a view) when contact forces are observed
        self._obs_buf = np.empty(n_state + (self._cfrc.size if self.contact_forces_in_obs else 0))
        self._obs_head = self._obs_buf[:n_state]
        self._obs_sig = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)
        if self.contact_forces_in_obs:
            self._cbuf = self._obs_buf[n_state:]  # clipped wrenches (contact cost, observation)
        else:
            self._cbuf = np.empty_like(self._cfrc)  # clipped wrenches (contact cost)
        self._torso_id = torso
        self._zlo, self._zhi = HEALTHY_Z_RANGE
        self._need_cfrc = self.contact_forces_in_obs or self.contact_cost_weight > 0
        # what the step path reads, bound in one tuple (one attribute lookup per step); qpos
        # is read through a memoryview, whose indexing gives a float 4 times faster than .item
        self._hot = (memoryview(self._qpos), self._ctrl, m, d, qa, qa + 2)
        # the arrays whose concatenation is the observation (fast path), else None
        self._obs_parts = None
        if self._obs_identity:
            self._obs_parts = (self._qpos, self._qvel) + \
                ((self._cbuf,) if self.contact_forces_in_obs else ())

        names = ["torso_x", "torso_y", "torso_z", "torso_qw", "torso_qx", "torso_qy",
                 "torso_qz", *JOINTS, "torso_vx", "torso_vy", "torso_vz", "torso_wx",
                 "torso_wy", "torso_wz", *(f"{j}_vel" for j in JOINTS)]
        if self.contact_forces_in_obs:
            bodies = ph.names("body")[1:]
            names += [f"cfrc_{b}_{c}" for b in bodies
                      for c in ("tx", "ty", "tz", "fx", "fy", "fz")]
        self.obs_names = tuple(names)
        self.action_names = tuple(n or f"actuator_{i}" for i, n in enumerate(ph.names("actuator")))
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        limited = m.actuator_ctrllimited.astype(bool)
        low = np.where(limited, lo * self.action_scale, -np.inf).astype(np.float32)
        high = np.where(limited, hi * self.action_scale, np.inf).astype(np.float32)
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(names),),
                                            dtype=np.float64)
        self._act_shape = (m.nu,)

    # -- tasks -------------------------------------------------------------------------------
    def _sample_task(self, rng: np.random.Generator) -> Task:
        cfg = self.task_config[self.family]
        if self.family == "ant_direction":
            dirs = cfg["directions"]
            return Task.make("ant_direction", direction=dirs[int(rng.integers(len(dirs)))])
        if self.family == "ant_velocity":
            lo, hi = cfg["velocity"]
            return Task.make("ant_velocity", velocity=float(rng.uniform(lo, hi)))
        (xl, xh), (yl, yh) = cfg["goal_x"], cfg["goal_y"]
        return Task.make("ant_goal", goal=(float(rng.uniform(xl, xh)),
                                           float(rng.uniform(yl, yh))))

    def _apply_task(self, task: Task) -> None:
        if task.family == "ant_direction":
            p = _check_params(task, ["direction"])
            params = (_DIRECTION, _check_direction(p["direction"]), 0.0)
        elif task.family == "ant_velocity":
            p = _check_params(task, ["velocity"])
            params = (_VELOCITY, check_range("velocity", p["velocity"], *VELOCITY_RANGE), 0.0)
        else:
            p = _check_params(task, ["goal"])
            params = (_GOAL, *check_goal(p["goal"]))
        self._pending = params  # takes effect at the next reset

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode of the current task (``options={"task": task}`` switches first)."""
        super().reset(seed=seed)
        self.apply_reset_options(options)
        self._code, self._p0, self._p1 = self._pending
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        rng = self.np_random
        s = RESET_NOISE_SCALE
        self._qpos[:] = m.qpos0 + rng.uniform(-s, s, size=m.nq)
        self._qvel[:] = s * rng.standard_normal(m.nv)
        q = self._qpos[self._iquat]
        q /= np.linalg.norm(q)
        mujoco.mj_forward(m, d)
        self._t = 0
        if self.contact_forces_in_obs:
            mujoco.mj_rnePostConstraint(m, d)
            contact_cost(self._cfrc, 0.0, out=self._cbuf)
        return self._observation(), {"task": self.task.name}

    def _observation(self) -> np.ndarray:
        if self._obs_parts:
            return np.concatenate(self._obs_parts)
        parts = [self._qpos[self._qpos_idx], self._qvel[self._qvel_idx]]
        if self.contact_forces_in_obs:
            parts.append(self._cbuf)
        return np.concatenate(parts)

    def _advance(self, action: Any) -> tuple[float, float, float, float]:
        """The physics shared by :meth:`step` and :meth:`step_into`: check ``action``, write
        it into ``ctrl``, step ``frame_skip`` times; return the control cost, the contact
        cost, the torso's x after the step and its x velocity over the step."""
        if self._t < 0:
            raise RuntimeError("AntEnv.step() called before reset(); call reset() first")
        a = action
        if type(a) is not np.ndarray or a.dtype is not _F64:
            a = np.asarray(a, dtype=np.float64)
        if a.shape != self._act_shape:
            raise ValueError(f"action must have shape {self._act_shape}, got {a.shape}")
        # the reward terms here and in step() are inlined copies of ctrl_cost, contact_cost,
        # survive_reward and the family terms (a Python call each costs about as much as the
        # term); keep them in step with those functions (test_ant_env checks the formulas)
        c_ctrl = self.ctrl_cost_weight * _mju_dot(a, a) / self._scale2
        if not math.isfinite(c_ctrl):  # NaN/inf entries (checked elementwise only then)
            self._reject_action(a)
        qpos, ctrl, m, d, ix, _ = self._hot
        x0 = qpos[ix]
        if self._inv_scale_arr is None:
            ctrl[:] = a
        else:  # a * (1 / action_scale), written into ctrl (one ufunc call)
            _multiply(a, self._inv_scale_arr, ctrl)
        _mj_step(m, d, self.frame_skip)
        if self._need_cfrc:
            _mj_rnePostConstraint(m, d)  # fills cfrc_ext (mj_step leaves it empty)
            cbuf = self._cbuf
            _clip(self._cfrc, _CLIP_LO, _CLIP_HI, cbuf)  # out= given by position (faster)
            c_contact = self.contact_cost_weight * _mju_dot(cbuf, cbuf)
        else:  # contact cost off and no contact forces observed: skip the extra pass
            c_contact = 0.0
        x = qpos[ix]
        return c_ctrl, c_contact, x, (x - x0) / self.dt

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` (8 torques in units of ``action_scale``) for ``frame_skip`` steps.

        The hot path: no name lookups, no allocation but the returned observation and info.
        """
        c_ctrl, c_contact, x, v_x = self._advance(action)
        qpos, _, m, d, _, iz = self._hot
        z = qpos[iz]
        ctrl_term = -c_ctrl
        contact_term = -c_contact
        # the info dict of base.reward_info, built directly (every value is a float already;
        # its keys are constants): info["reward_terms"] and info["reward_<term>"]
        code = self._code
        if code == _DIRECTION:  # forward_reward
            terms = {"forward": self._p0 * v_x}
        elif code == _VELOCITY:  # velocity_error
            terms = {"velocity_error": -abs(v_x - self._p0), "velocity_bonus": VELOCITY_BONUS}
        else:  # goal_distance
            terms = {"goal_distance": -(abs(x - self._p0) + abs(qpos[self._iy] - self._p1)),
                     "goal_bonus": GOAL_BONUS}
        terms["ctrl_cost"] = ctrl_term
        terms["contact_cost"] = contact_term
        terms["survive"] = SURVIVE_REWARD
        info = {"reward_terms": terms}
        info.update(zip(_INFO_KEYS[code], terms.values()))
        reward = sum(terms.values())  # as reward_info sums them (same order)
        t = self._t = self._t + 1
        if self._obs_parts:
            _mj_getState(m, d, self._obs_head, self._obs_sig)  # [qpos, qvel]
            obs = self._obs_buf.copy()
        else:
            obs = self._observation()
        return obs, reward, not (self._zlo <= z <= self._zhi), t >= self.horizon, info

    def step_into(self, action: np.ndarray, obs_out: np.ndarray) -> tuple[float, bool, bool]:
        """:meth:`step` without the info dict, the observation written into ``obs_out`` (a
        C-contiguous float64 row): the vector envs' path (:mod:`aedist_ros.sim.parallel`).

        The same physics (:meth:`_advance`) and the same float operations in the same order
        as :meth:`step` (the reward is the left-to-right sum of the terms, as
        ``sum(terms.values())``), so the observation, reward and flags are bitwise those of
        :meth:`step` (tested)."""
        c_ctrl, c_contact, x, v_x = self._advance(action)
        qpos, _, m, d, _, iz = self._hot
        z = qpos[iz]
        code = self._code
        if code == _DIRECTION:
            reward = 0 + self._p0 * v_x
        elif code == _VELOCITY:
            reward = 0 + -abs(v_x - self._p0) + VELOCITY_BONUS
        else:
            reward = 0 + -(abs(x - self._p0) + abs(qpos[self._iy] - self._p1)) + GOAL_BONUS
        reward = reward + -c_ctrl + -c_contact + SURVIVE_REWARD
        t = self._t = self._t + 1
        if self._obs_parts and not self.contact_forces_in_obs:
            _mj_getState(m, d, obs_out, self._obs_sig)     # [qpos, qvel] straight into the row
        elif self._obs_parts:
            _mj_getState(m, d, self._obs_head, self._obs_sig)
            obs_out[:] = self._obs_buf
        else:
            obs_out[:] = self._observation()
        return reward, not (self._zlo <= z <= self._zhi), t >= self.horizon

    def _reject_action(self, a: np.ndarray) -> None:
        self.check_action(a)  # raises for NaN / inf entries, naming how many
        raise ValueError("action entries are finite but so large that sum(a^2) overflows; "
                         "actions must be finite with magnitude below about 1e150 "
                         f"(the motors clamp to {self.action_space.low[0]:g}.."
                         f"{self.action_space.high[0]:g})")

    def render(self) -> Optional[np.ndarray]:
        """An RGB frame (H, W, 3) uint8 from a camera tracking the torso ("rgb_array" mode)."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self._model, 480, 480)
            except Exception as exc:  # mujoco.FatalError when no OpenGL context can be made
                raise RuntimeError(f"cannot create a MuJoCo renderer ({exc}); rendering needs an "
                                   "OpenGL backend: set MUJOCO_GL=egl (GPU/headless) or "
                                   "MUJOCO_GL=osmesa before importing mujoco") from None
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self._torso_id
            cam.distance, cam.elevation, cam.azimuth = 4.0, -25.0, 90.0
            self._camera = cam
        self._renderer.update_scene(self._data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
