"""rllab's Ant as cbfinn/maml_rl trains on it (``aedist_ros/AntRllab-v0``, ``mjcf/ant_rllab.xml``).

This is the Ant that reproduces the reference (``TfEnv(normalize(AntEnvRandDirec()))`` and its
velocity / goal siblings in cbfinn/maml_rl, on rllab's ``MujocoEnv``). The project's own Ant
(:mod:`aedist_ros.sim.ant`, kept as it is) differs in model, step, observation, action units
and reset; :mod:`aedist_ros.sim.conventions` names the two. Families, with the same task
parameters and distributions (``params/tasks/ant.yaml``) as the project's Ant:

* ``ant_direction_rllab``: ``direction`` in {-1, +1}. Reward
  ``forward + ctrl_cost + contact_cost + survive``, ``forward = direction * v_x``.
* ``ant_velocity_rllab``: ``velocity`` in [0, 3] m/s. Reward ``velocity_error +
  velocity_bonus + ctrl_cost + contact_cost + survive``, ``velocity_error = -|v_x - velocity|``,
  ``velocity_bonus = 1.0``.
* ``ant_goal_rllab``: ``goal`` in [-3, 3]^2 m. Reward ``goal_distance + goal_bonus +
  ctrl_cost + contact_cost + survive``, ``goal_distance = -(|c_x - g_x| + |c_y - g_y|)`` with
  ``c`` the robot's centre of mass, ``goal_bonus = 4.0``.

The reference's conventions, each reproduced here:

* **Actions** (rllab ``normalize()``): the policy acts in [-1, 1]^8; the motors get
  ``u = lb + (a + 1) / 2 (ub - lb)`` clipped to ``[lb, ub]`` = ``clip(150 a, -150, 150)`` N m
  (gear 1, ctrlrange +-150). A Gaussian policy of std 1 thus explores with +-150 N m.
* **Control cost** ``-0.5e-2 sum((u / 150)^2)``: on the clipped action, at most 0.04 a step.
* **Step**: one RK4 step of 0.02 s per action (frame skip 1), then ``mj_forward`` as rllab's
  ``model.forward()``, then ``mj_rnePostConstraint`` (MuJoCo 1.31 filled ``cfrc_ext`` in
  ``mj_forward``; MuJoCo >= 2 leaves it to that call).
* **Velocity** ``v_x``: the instantaneous x velocity of the torso subtree's centre of mass, i.e.
  of the whole robot (rllab's ``get_body_comvel('torso')``, mass-weighted body velocities;
  MuJoCo's ``subtree_linvel``).
* **Contact cost** ``-0.5e-3 sum(clip(cfrc_ext, -1, 1)^2)`` over every ``cfrc_ext`` row (all 14
  bodies, the world's row included, 84 values).
* **Survive bonus** 0.05 a step.
* **Reset**: ``qpos = init_qpos + 0.01 N(0, 1)`` (the torso quaternion too, not renormalised,
  as rllab), ``qvel = 0.1 N(0, 1)``, ``init_qpos`` = the model's keyframe ``init`` (torso at
  0.55 m, ankles at +-1 rad).
* **Termination**: the state ``[qpos, qvel]`` is not finite, or the torso height leaves
  [0.2, 1.0] m. A state MuJoCo had to reset (its bad-qpos / qvel / qacc warnings) counts as
  non-finite. ``truncated`` from step ``horizon`` on (200).

Observation (125 float64, named in ``obs_names``), rllab's ``get_current_obs``:

======= ============================ ==================================================
index   names                        meaning
======= ============================ ==================================================
0-14    qpos_*                       root x, y, z (m), quaternion w, x, y, z; then hip_1,
                                     ankle_1, ..., hip_4, ankle_4 (rad)
15-28   qvel_*                       root linear (world, m/s) and angular (rad/s)
                                     velocity, then the 8 joint velocities
29-112  cfrc_<body>_<c>              ``clip(cfrc_ext, -1, 1)`` of all 14 bodies (world
                                     first), c in (tx, ty, tz, fx, fy, fz)
113-121 torso_xmat_<ij>              torso rotation matrix, row-major
122-124 com_x, com_y, com_z          centre of mass of the torso subtree (whole robot), m
======= ============================ ==================================================

Action (``action_names``, 8 dims in [-1, 1]): normalised torques of hip_4, ankle_4, hip_1,
ankle_1, hip_2, ankle_2, hip_3, ankle_3 (the reference's actuator order).

Every reward term is in ``info`` (``info["reward_terms"]``, ``info["reward_<term>"]``, as
:func:`aedist_ros.sim.base.reward_info`); costs are stored as their negative contribution and
the terms sum to the reward. The contact semantics of MuJoCo 1.31 cannot be reproduced exactly
by MuJoCo >= 2; ``mjcf/ant_rllab.xml`` says which approximation is used and why.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Optional

import mujoco
import numpy as np
from gymnasium import spaces

from aedist_ros.resources import find_data_file
from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.sim import ant
from aedist_ros.sim.base import (check_positive_int, check_weight, family_config_arg, Task,
                                 TaskEnv)
from aedist_ros.sim.conventions import ANT_RLLAB_FAMILIES, base_family
from aedist_ros.sim.physics import MJCFError, Physics

#: The rllab families hosted here (the project's Ant families with the ``_rllab`` suffix).
FAMILIES = ANT_RLLAB_FAMILIES
#: Default MJCF model: the port of rllab's ant.xml.
DEFAULT_MODEL_PATH = Path(find_data_file("mjcf", "ant_rllab.xml"))
#: Keyframe holding rllab's ``init_qpos``.
INIT_KEY = "init"
#: Reset noise (rllab ``MujocoEnv.reset_mujoco``): qpos += QPOS_NOISE N(0,1), qvel = QVEL_NOISE N.
QPOS_NOISE = 0.01
QVEL_NOISE = 0.1
#: Reward constants (cbfinn/maml_rl), shared with the project's Ant.
CTRL_COST_WEIGHT = ant.CTRL_COST_WEIGHT
CONTACT_COST_WEIGHT = ant.CONTACT_COST_WEIGHT
SURVIVE_REWARD = ant.SURVIVE_REWARD
VELOCITY_BONUS = ant.VELOCITY_BONUS
GOAL_BONUS = ant.GOAL_BONUS
HEALTHY_Z_RANGE = ant.HEALTHY_Z_RANGE
#: task parameter ranges: the same task spaces as the project's Ant (family records read them)
VELOCITY_RANGE = ant.VELOCITY_RANGE
GOAL_RANGE = ant.GOAL_RANGE
TORSO_BODY = "torso"
#: what ``task_in_observation`` appends, per (project) family: the task's parameters, as the
#: reference's oracle envs (AntEnvOracle appends the goal velocity, AntEnvDirecOracle the
#: direction, AntEnvRandGoalOracle the goal)
TASK_OBS_NAMES = {"ant_direction": ("task_direction",), "ant_velocity": ("task_velocity",),
                  "ant_goal": ("task_goal_x", "task_goal_y")}
ROOT_JOINT = "root"

_WARN_BAD = (int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
             int(mujoco.mjtWarning.mjWARN_BADQACC))
_mju_dot = mujoco.mju_dot
_mj_step, _mj_forward = mujoco.mj_step, mujoco.mj_forward
_mj_rnePostConstraint, _mj_subtreeVel = mujoco.mj_rnePostConstraint, mujoco.mj_subtreeVel
_clip = np.clip


def normalized_to_ctrl(action: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """rllab ``normalize()``: ``lb + (a + 1) / 2 (ub - lb)``, clipped to ``[lb, ub]``."""
    return _clip(lb + (np.asarray(action, dtype=np.float64) + 1.0) * 0.5 * (ub - lb), lb, ub)


class AntRllabEnv(TaskEnv):
    """rllab's Ant (see the module docstring) hosting the three ``*_rllab`` families.

    Parameters
    ----------
    family:
        One of :data:`FAMILIES`; a given ``task``'s family takes precedence.
    task:
        Initial task (None: the family's default, a fixed-seed draw).
    horizon:
        Episode length in steps (200, the reference's); ``truncated`` from then on.
    model_path:
        MJCF file (None: ``mjcf/ant_rllab.xml``). It needs body ``torso`` with free joint
        ``root``, a keyframe ``init`` and limited actuators. A missing file raises
        FileNotFoundError, a malformed one :class:`~aedist_ros.sim.physics.MJCFError`.
    seed:
        Seeds the reset noise and the task sampler (None: OS entropy); ``reset(seed=)``
        reseeds the reset noise only.
    task_config:
        Task distributions, as :func:`aedist_ros.sim.ant.load_family_config` returns them
        (keys are the project's family names, e.g. ``ant_direction``) or a YAML path; None:
        ``params/tasks/ant.yaml``.
    ctrl_cost_weight, contact_cost_weight:
        Cost weights (0.5e-2 and 0.5e-3, the reference's).
    render_mode:
        None or ``"rgb_array"`` (needs an OpenGL backend, e.g. ``MUJOCO_GL=egl``).
    task_in_observation:
        Append the current task's parameters to the observation (``TASK_OBS_NAMES``: the
        direction, the target velocity or the goal), as the reference's oracle envs do: one
        TRPO policy trained on it over the task distribution is the family's oracle (for
        example ``train_maml --algo pretrain`` with ``env_kwargs: {task_in_observation:
        true}``). The env then hosts only tasks with as many parameters.
    """

    families = FAMILIES
    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, family: Optional[str] = "ant_direction_rllab",
                 task: Optional[Task] = None, horizon: int = 200,
                 model_path: Optional[str | os.PathLike] = None, seed: Optional[int] = None,
                 task_config: Optional[Mapping[str, Any] | str | os.PathLike] = None,
                 ctrl_cost_weight: float = CTRL_COST_WEIGHT,
                 contact_cost_weight: float = CONTACT_COST_WEIGHT,
                 render_mode: Optional[str] = None, task_in_observation: bool = False) -> None:
        if not isinstance(task_in_observation, (bool, np.bool_)):
            raise ValueError(f"task_in_observation must be true or false, got "
                             f"{task_in_observation!r}")
        check_positive_int("horizon", horizon)
        self.check_render_mode(render_mode)
        self.ctrl_cost_weight = check_weight("ctrl_cost_weight", ctrl_cost_weight)
        self.contact_cost_weight = check_weight("contact_cost_weight", contact_cost_weight)
        self.task_config = family_config_arg(task_config, ant.validate_family_config,
                                             ant.load_family_config, ant.family_config)
        make_rng(seed)  # validates the seed
        seeds = spawn_seeds(seed, 2)  # reset noise, task sampling
        self.horizon = int(horizon)
        self.render_mode = render_mode
        self.model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
        self.physics = Physics.from_xml_path(self.model_path)
        self._setup()
        self.dt = self.physics.timestep  # frame skip 1
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.dt))}
        self._renderer = None
        self.task_in_observation = False
        self._n_task_obs = 0    # task values appended to the observation
        super().__init__(family=family, task=task)
        if task_in_observation:   # the reference's oracle envs: the task joins the observation
            self.task_in_observation = True
            names = TASK_OBS_NAMES[base_family(self.family)]
            self.obs_names = self.obs_names + names
            self._n_task_obs = len(names)
            self._obs_len += len(names)
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self._obs_len,),
                                                dtype=np.float64)
        self._task_rng = make_rng(seeds[1])
        self.np_random = make_rng(seeds[0])
        self._t = -1

    # -- set-up ------------------------------------------------------------------------------
    def _setup(self) -> None:
        ph = self.physics
        m, d = ph.model, ph.data
        try:
            root = ph.id("joint", ROOT_JOINT)
            torso = ph.id("body", TORSO_BODY)
            key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, INIT_KEY)
        except KeyError as exc:
            raise MJCFError(f"rllab Ant model {self.model_path} lacks a required element "
                            f"({exc}); it needs body {TORSO_BODY!r} with free joint "
                            f"{ROOT_JOINT!r}") from None
        if key < 0:
            raise MJCFError(f"rllab Ant model {self.model_path} lacks the keyframe "
                            f"{INIT_KEY!r} (the initial pose)")
        if int(m.jnt_type[root]) != int(mujoco.mjtJoint.mjJNT_FREE) or \
                int(m.jnt_bodyid[root]) != torso or int(m.jnt_qposadr[root]) != 0:
            raise MJCFError(f"joint {ROOT_JOINT!r} must be the first joint, the free joint of "
                            f"body {TORSO_BODY!r}, in {self.model_path}")
        if m.nu < 1 or not m.actuator_ctrllimited.all():
            raise MJCFError(f"rllab Ant model {self.model_path} needs actuators with a "
                            "ctrlrange (the normalised action maps onto it)")
        self._model, self._data = m, d
        self._init_qpos = m.key_qpos[key].copy()
        self._init_qvel = np.zeros(m.nv)
        self._lb = m.actuator_ctrlrange[:, 0].copy()
        self._ub = m.actuator_ctrlrange[:, 1].copy()
        self._scaling = (self._ub - self._lb) * 0.5
        self._torso = self._torso_id = torso
        self._zlo, self._zhi = HEALTHY_Z_RANGE
        self._cfrc = d.cfrc_ext.reshape(-1)  # every row, the world's included (a view)
        self._cbuf = np.empty_like(self._cfrc)
        self._n_state = m.nq + m.nv  # obs[:n_state] is the state [qpos, qvel]
        self._act_shape = (m.nu,)
        bodies = [n or f"body_{i}" for i, n in enumerate(ph.names("body"))]
        joints = ph.names("joint")
        qpos_names = ["qpos_root_x", "qpos_root_y", "qpos_root_z", "qpos_root_qw",
                      "qpos_root_qx", "qpos_root_qy", "qpos_root_qz"] + \
            [f"qpos_{j}" for j in joints[1:]]
        qvel_names = ["qvel_root_vx", "qvel_root_vy", "qvel_root_vz", "qvel_root_wx",
                      "qvel_root_wy", "qvel_root_wz"] + [f"qvel_{j}" for j in joints[1:]]
        if len(qpos_names) != m.nq or len(qvel_names) != m.nv:
            raise MJCFError(f"rllab Ant model {self.model_path}: every joint but the root must "
                            "be a hinge or slide joint")
        names = qpos_names + qvel_names
        names += [f"cfrc_{b}_{c}" for b in bodies for c in ("tx", "ty", "tz", "fx", "fy", "fz")]
        names += [f"torso_xmat_{i}{j}" for i in range(3) for j in range(3)]
        names += ["com_x", "com_y", "com_z"]
        self.obs_names = tuple(names)
        self.action_names = tuple(n or f"actuator_{i}" for i, n in enumerate(ph.names("actuator")))
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m.nu,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(names),),
                                            dtype=np.float64)
        self._obs_len = len(names)

    # -- tasks: the project's Ant families' sampling and validation, under the rllab names ----
    def _sample_task(self, rng: np.random.Generator) -> Task:
        shim = _FamilyShim(base_family(self.family), self.task_config)
        return Task(self.family, ant.AntEnv._sample_task(shim, rng).params)

    def _apply_task(self, task: Task) -> None:
        shim = _FamilyShim(base_family(task.family), self.task_config)
        ant.AntEnv._apply_task(shim, Task(shim.family, task.params))  # validates (ValueError)
        n = self._n_task_obs
        if self.task_in_observation and len(TASK_OBS_NAMES[shim.family]) != n:
            raise ValueError(f"task {task.name!r} has {len(TASK_OBS_NAMES[shim.family])} "
                             f"parameter(s), but with task_in_observation this env's "
                             f"observation holds {n}: it hosts only tasks of its family's size")
        self._pending = shim._pending  # (family code, p0, p1); takes effect at the next reset

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode of the current task (``options={"task": task}`` switches first)."""
        super().reset(seed=seed)
        self.apply_reset_options(options)
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        # rllab's reset_mujoco: normal noise on qpos (quaternion too) and qvel, in that order
        noise = self.np_random.standard_normal(m.nq + m.nv)
        d.qpos[:] = self._init_qpos + QPOS_NOISE * noise[:m.nq]
        d.qvel[:] = self._init_qvel + QVEL_NOISE * noise[m.nq:]
        self._kind, self._p0, self._p1 = self._pending
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        self._warnings = self._bad_warnings()
        self._t = 0
        return self._observation(), {"task": self.task.name}

    def _bad_warnings(self) -> int:
        """Count of MuJoCo's bad-state warnings (it resets such a state to the model's)."""
        n = self._data.warning.number
        return int(n[_WARN_BAD[0]] + n[_WARN_BAD[1]] + n[_WARN_BAD[2]])

    def _observation(self) -> np.ndarray:
        d = self._data
        _clip(self._cfrc, -1.0, 1.0, out=self._cbuf)
        if self.task_in_observation:
            task = (self._p0, self._p1)[:self._n_task_obs]
            return np.concatenate((d.qpos, d.qvel, self._cbuf, d.xmat[self._torso],
                                   d.subtree_com[self._torso], task))
        return np.concatenate((d.qpos, d.qvel, self._cbuf, d.xmat[self._torso],
                               d.subtree_com[self._torso]))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply a normalised action (8 values; rllab maps it to +-150 N m and clips)."""
        if self._t < 0:
            raise RuntimeError("AntRllabEnv.step() called before reset(); call reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._act_shape:
            raise ValueError(f"action must have shape {self._act_shape}, got {a.shape}")
        if not np.isfinite(a).all():
            self.check_action(a)  # raises, naming how many entries are NaN / infinite
        m, d = self._model, self._data
        u = normalized_to_ctrl(a, self._lb, self._ub)  # rllab normalize(): scaled, clipped
        d.ctrl[:] = u
        _mj_step(m, d)                  # one RK4 step of 0.02 s (frame skip 1)
        _mj_forward(m, d)               # rllab's model.forward() after the step
        _mj_rnePostConstraint(m, d)     # cfrc_ext (MuJoCo 1.31 did it in mj_forward)
        _mj_subtreeVel(m, d)            # subtree_linvel: the whole robot's COM velocity
        torso = self._torso
        u /= self._scaling
        ctrl_term = -self.ctrl_cost_weight * _mju_dot(u, u)
        obs = self._observation()       # also clips cfrc_ext into self._cbuf
        contact_term = -self.contact_cost_weight * _mju_dot(self._cbuf, self._cbuf)
        kind = self._kind
        if kind == ant._DIRECTION:
            main = self._p0 * float(d.subtree_linvel[torso, 0])
            terms = {"forward": main}
        elif kind == ant._VELOCITY:
            main = -abs(float(d.subtree_linvel[torso, 0]) - self._p0)
            terms = {"velocity_error": main, "velocity_bonus": VELOCITY_BONUS}
        else:
            com = d.subtree_com[torso]
            main = -(abs(float(com[0]) - self._p0) + abs(float(com[1]) - self._p1))
            terms = {"goal_distance": main, "goal_bonus": GOAL_BONUS}
        terms["ctrl_cost"] = ctrl_term
        terms["contact_cost"] = contact_term
        terms["survive"] = SURVIVE_REWARD
        info: dict[str, Any] = {"reward_terms": terms}
        for k, v in terms.items():
            info["reward_" + k] = v
        reward = sum(terms.values())
        warned = self._bad_warnings()
        finite = warned == self._warnings and bool(np.isfinite(obs[:self._n_state]).all())
        self._warnings = warned
        z = obs[2]
        terminated = not (finite and self._zlo <= z <= self._zhi)
        self._t += 1
        return obs, float(reward), terminated, self._t >= self.horizon, info

    # the project Ant's offscreen rendering (a camera tracking the torso) and its clean-up
    render = ant.AntEnv.render
    close = ant.AntEnv.close


class _FamilyShim:
    """What :class:`~aedist_ros.sim.ant.AntEnv`'s task methods read: ``family`` (a project
    Ant family), ``task_config``; they leave the parsed task in ``_pending``."""

    def __init__(self, family: str, task_config: Mapping[str, Any]) -> None:
        self.family, self.task_config = family, task_config
        self._pending: tuple = ()


__all__ = ["AntRllabEnv", "FAMILIES", "normalized_to_ctrl"]
