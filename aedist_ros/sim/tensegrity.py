"""The MuJoCo 6-bar tensegrity robot (``mjcf/tensegrity_6bar.xml``) and its incline task family.

Robot: the icosahedral 6-bar (three pairs of parallel 1.5 m, 3.5 kg struts along x, y, z; 24
tension-only cables, each driven by one actuator whose control is the cable's rest length).
The physical parameters, with units, are documented in the MJCF file's header comment.

Task family ``tensegrity_incline`` (parameters in degrees):

* ``incline`` in [-30, 30]: slope of the ground along the heading; positive = the heading points
  uphill, negative = downhill.
* ``heading`` in [-180, 180] (default 0): the direction of travel in the world x-y plane.

MAML's ``sample_tasks`` draws from the distribution in ``params/tasks/tensegrity.yaml``
(:func:`load_family_config`; by default incline ~ U(-30, 30), heading fixed at 0).

**Inclines by tilting gravity.** The ground stays the plane z = 0 and, at each reset, the
gravity vector is tilted by the slope: ``g = 9.81 * (-sin(i) cos(h), -sin(i) sin(h), -cos(i))``
m/s^2 for incline i and heading h. For a uniform, rigid, infinite plane this is physically exact
in the plane's frame (the robot cannot tell the plane is level and gravity tilted from a tilted
plane under vertical gravity), and it lets :meth:`TensegrityEnv.set_task` change the incline
without recompiling the model. The robot's initial pose is turned by the heading, so every
heading gives the same dynamics in the task frame (below).

**Task frame.** x along the heading (uphill for a positive incline), z the plane normal, y = z x x.
Observations and the reward are expressed in it.

Reward (every term in ``info`` through :func:`~aedist_ros.sim.base.reward_info`; they sum to
the reward):

* ``forward``: the centre of mass's mean velocity along the heading over the environment step,
  ``(x_after - x_before) / dt`` in m/s, ``dt = frame_skip * timestep`` (0.05 s by default).
* ``ctrl_cost``: ``-ctrl_cost_weight * sum(a^2)`` over the 24 actions as given (weight 0.5e-2,
  as the project's Ant).

The centre of mass is the mean of the 12 end-cap centres (all struts have equal mass and are
symmetric about their midpoints, so this is exact). Episodes never terminate (a tensegrity
cannot fall over), except when MuJoCo reports a diverged simulation (``info["sim_diverged"]``);
they are truncated at ``horizon`` steps.

Action (``action_names`` = the 24 actuator names ``cable_<end>_<end>``, float32 in [-1, 1]):
``rest_length = L0 + a * span`` with ``L0`` the pretensioned nominal rest length and ``span``
half the actuator's control range (from the MJCF: L0 = 0.785 m, span = 0.286 m, so a = -1 reels
the cable in to 0.499 m, a = +1 pays it out to 1.072 m). Entries beyond [-1, 1] are clipped; the
control cost uses the action as given.

Observation (``obs_names``, float64, 100 dimensions, task frame):

====== ============================== ======================================================
index  names                          meaning
====== ============================== ======================================================
0      com_z                          height of the centre of mass above the ground (m)
1-3    com_vx, com_vy, com_vz         centre-of-mass velocity (m/s)
4-39   pos_<end>_x/y/z                the 12 end-cap centres relative to the centre of mass
                                      (m), ends x0m, x0p, x1m, ... z1p (strut + m/p end)
40-75  vel_<end>_x/y/z                their velocities relative to the centre-of-mass
                                      velocity (m/s)
76-99  len_<cable>                    the 24 cable lengths, anchor to anchor (m)
====== ============================== ======================================================

The absolute position in the plane is left out: the dynamics do not depend on it.

Passive behaviour (neutral actions, measured): the robot stays put on inclines from -20 to
+17.5 degrees (it sags by a few cm); from +20 degrees it rolls back down the slope and at -30
degrees it rolls forward down it, reaching about 8 m/s within 20 s (air drag bounds it near
10 m/s). Tasks with |incline| >= 20 therefore start a passive tumble the policy has to fight
(or may exploit, downhill).

Initial state: the robot at rest on its closed cable triangle (x0m, y0m, z0m) on level ground
(found once per model file by letting it settle under neutral actions), turned by the heading,
with seeded noise: every strut centre moved by U(-s, s) m per axis and every velocity component
drawn from U(-s, s) (m/s, rad/s), s = ``reset_noise_scale`` (0.005), then lifted so the lowest
end cap sits as deep as at rest.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional

import mujoco
import numpy as np
from gymnasium import spaces

from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.resources import find_data_file
from aedist_ros.sim.base import (check_positive_int, check_range, check_weight,
                                 family_config_arg, load_family_yaml, reward_info, Task,
                                 TaskEnv)
from aedist_ros.sim.physics import MJCFError, Physics

# -- constants --------------------------------------------------------------------------------
FAMILY = "tensegrity_incline"
FAMILIES = (FAMILY,)
#: Allowed incline (degrees; positive = uphill along the heading).
INCLINE_RANGE = (-30.0, 30.0)
#: Allowed heading (degrees, direction of travel in the world x-y plane).
HEADING_RANGE = (-180.0, 180.0)
#: Task parameters and their defaults (degrees).
TASK_PARAMS = {"incline": None, "heading": 0.0}
#: Magnitude of gravity (m/s^2); its direction is set by the task.
GRAVITY = 9.81
#: Default control-cost weight (the project's Ant uses the same 0.5e-2 on sum(a^2)).
CTRL_COST_WEIGHT = 0.5e-2
#: Default MuJoCo steps per environment step: 40 x 1.25 ms = 50 ms, 20 Hz control.
FRAME_SKIP = 40
#: Default episode length in environment steps (200 x 50 ms = 10 s).
HORIZON = 200
#: Default reset noise scale (m for strut-centre offsets; m/s and rad/s for velocities).
RESET_NOISE_SCALE = 0.005
#: Simulated time (s) the robot is left to settle, under neutral actions on level ground, to find
#: the resting pose of a model file.
SETTLE_SECONDS = 2.5

#: Struts: pairs x0/x1, y0/y1, z0/z1 (parallel to x, y, z in the canonical frame).
BARS = ("x0", "x1", "y0", "y1", "z0", "z1")
#: End caps: strut name + "m" (the end at -L/2 along the strut) or "p" (at +L/2).
ENDS = tuple(b + s for b in BARS for s in "mp")
AXES = ("x", "y", "z")

#: Default task distribution (used when ``params/tasks/tensegrity.yaml`` cannot be found; the
#: shipped YAML holds the same values).
DEFAULT_FAMILY_CONFIG: dict[str, Any] = {
    "incline": {"distribution": "uniform", "low": -30.0, "high": 30.0},
    "heading": {"distribution": "fixed", "value": 0.0},
    "sweep": {"incline": [-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0], "heading": 0.0},
}


# -- data files ------------------------------------------------------------------------------
#: Default MJCF model of the robot.
DEFAULT_MODEL_PATH = Path(find_data_file("mjcf", "tensegrity_6bar.xml"))
#: Default task-distribution file.
DEFAULT_CONFIG_PATH = Path(find_data_file("params", "tasks", "tensegrity.yaml"))


# -- task parameters -------------------------------------------------------------------------
def check_task_params(params: Mapping[str, Any]) -> tuple[float, float]:
    """Validate ``{"incline": deg, "heading": deg}``; return ``(incline, heading)`` in degrees.

    ``incline`` is required and must lie in [-30, 30]; ``heading`` defaults to 0 and must lie in
    [-180, 180]. Unknown parameters raise ValueError.
    """
    unknown = sorted(set(map(str, params)) - set(TASK_PARAMS))
    if unknown:
        raise ValueError(f"unknown {FAMILY} task parameters {unknown}; allowed: "
                         f"{', '.join(TASK_PARAMS)}")
    if "incline" not in params:
        raise ValueError(f"a {FAMILY} task needs 'incline' (degrees in "
                         f"[{INCLINE_RANGE[0]:g}, {INCLINE_RANGE[1]:g}])")
    incline = check_range("incline", params["incline"], *INCLINE_RANGE)
    heading = check_range("heading", params.get("heading", 0.0), *HEADING_RANGE)
    return incline, heading


def make_task(incline: float, heading: float = 0.0) -> Task:
    """A validated ``tensegrity_incline`` task (degrees)."""
    incline, heading = check_task_params({"incline": incline, "heading": heading})
    return Task.make(FAMILY, incline=incline, heading=heading)


def gravity_vector(incline_deg: float, heading_deg: float = 0.0,
                   g: float = GRAVITY) -> np.ndarray:
    """World gravity (m/s^2) that makes the level floor an ``incline_deg`` slope along the heading.

    ``g * (-sin(i) cos(h), -sin(i) sin(h), -cos(i))``: a positive incline pulls the robot back
    against the heading (uphill ahead).
    """
    i, h = math.radians(incline_deg), math.radians(heading_deg)
    return np.array([-g * math.sin(i) * math.cos(h), -g * math.sin(i) * math.sin(h),
                     -g * math.cos(i)])


# -- task distribution config ----------------------------------------------------------------
_DIST_KEYS = {"fixed": {"value"}, "uniform": {"low", "high"}, "choice": {"values"}}
_PARAM_RANGE = {"incline": INCLINE_RANGE, "heading": HEADING_RANGE}


def _validate_dist(name: str, spec: Any) -> dict[str, Any]:
    low, high = _PARAM_RANGE[name]
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        spec = {"distribution": "fixed", "value": spec}
    if not isinstance(spec, Mapping):
        raise ValueError(f"config '{name}' must be a number or a mapping with 'distribution' "
                         f"(fixed, uniform or choice), got {spec!r}")
    kind = spec.get("distribution")
    if kind not in _DIST_KEYS:
        raise ValueError(f"config '{name}.distribution' must be one of "
                         f"{', '.join(_DIST_KEYS)}, got {kind!r}")
    keys = set(map(str, spec)) - {"distribution"}
    need = _DIST_KEYS[kind]
    if keys != need:
        raise ValueError(f"config '{name}' with distribution {kind!r} takes exactly the keys "
                         f"{sorted(need)}, got {sorted(keys)}")
    if kind == "fixed":
        return {"distribution": kind, "value": check_range(f"{name}.value", spec["value"],
                                                           low, high)}
    if kind == "uniform":
        lo = check_range(f"{name}.low", spec["low"], low, high)
        hi = check_range(f"{name}.high", spec["high"], low, high)
        if lo > hi:
            raise ValueError(f"config '{name}' needs low <= high, got low={lo:g}, high={hi:g}")
        return {"distribution": kind, "low": lo, "high": hi}
    values = spec["values"]
    if not isinstance(values, (list, tuple)) or not values:
        raise ValueError(f"config '{name}.values' must be a non-empty list of numbers in "
                         f"[{low:g}, {high:g}], got {values!r}")
    return {"distribution": kind,
            "values": [check_range(f"{name}.values[{i}]", v, low, high)
                       for i, v in enumerate(values)]}


def validate_family_config(config: Any) -> dict[str, Any]:
    """Validate a task-distribution mapping; return it completed with the defaults.

    Keys: ``incline`` and ``heading`` (degrees), each a number (fixed) or a mapping
    ``{distribution: fixed, value: v}``, ``{distribution: uniform, low: a, high: b}`` or
    ``{distribution: choice, values: [...]}``, within [-30, 30] and [-180, 180]; ``sweep``
    (``{incline: [...], heading: h}``, the evaluation grid of :func:`sweep_tasks`); and an
    optional ``family: tensegrity_incline``. Missing keys take :data:`DEFAULT_FAMILY_CONFIG`;
    unknown keys or out-of-range values raise ValueError.
    """
    if config is None:
        config = {}
    if not isinstance(config, Mapping):
        raise ValueError(f"the tensegrity task config must be a mapping, "
                         f"got {type(config).__name__}")
    allowed = {"family", "incline", "heading", "sweep"}
    unknown = sorted(set(map(str, config)) - allowed)
    if unknown:
        raise ValueError(f"unknown keys {unknown} in the tensegrity task config; allowed: "
                         f"{', '.join(sorted(allowed))}")
    if config.get("family", FAMILY) != FAMILY:
        raise ValueError(f"the tensegrity task config is for family {FAMILY!r}, "
                         f"got family {config.get('family')!r}")
    merged = {**DEFAULT_FAMILY_CONFIG, **{k: v for k, v in config.items() if k != "family"}}
    out: dict[str, Any] = {"family": FAMILY,
                           "incline": _validate_dist("incline", merged["incline"]),
                           "heading": _validate_dist("heading", merged["heading"])}
    sweep = merged["sweep"]
    if not isinstance(sweep, Mapping):
        raise ValueError(f"config 'sweep' must be a mapping {{incline: [...], heading: h}}, "
                         f"got {sweep!r}")
    bad = sorted(set(map(str, sweep)) - {"incline", "heading"})
    if bad:
        raise ValueError(f"unknown keys {bad} in config 'sweep'; allowed: heading, incline")
    incl = sweep.get("incline", DEFAULT_FAMILY_CONFIG["sweep"]["incline"])
    if not isinstance(incl, (list, tuple)) or not incl:
        raise ValueError(f"config 'sweep.incline' must be a non-empty list of degrees in "
                         f"[{INCLINE_RANGE[0]:g}, {INCLINE_RANGE[1]:g}], got {incl!r}")
    out["sweep"] = {
        "incline": [check_range(f"sweep.incline[{i}]", v, *INCLINE_RANGE)
                    for i, v in enumerate(incl)],
        "heading": check_range("sweep.heading", sweep.get("heading", 0.0), *HEADING_RANGE)}
    return out


def load_family_config(path: Optional[str | os.PathLike] = None) -> dict[str, Any]:
    """Read and validate the tensegrity task distribution from YAML (``yaml.safe_load``).

    ``path=None`` reads the shipped ``params/tasks/tensegrity.yaml`` (or uses
    :data:`DEFAULT_FAMILY_CONFIG` when the file is not installed). A missing explicit path raises
    FileNotFoundError; bad YAML, unknown keys or out-of-range values raise ValueError.
    """
    return load_family_yaml(path, DEFAULT_CONFIG_PATH, DEFAULT_FAMILY_CONFIG,
                            validate_family_config, "tensegrity task config")


def _draw(spec: Mapping[str, Any], rng: np.random.Generator) -> float:
    kind = spec["distribution"]
    if kind == "fixed":
        return float(spec["value"])
    if kind == "uniform":
        return float(rng.uniform(spec["low"], spec["high"]))
    values = spec["values"]
    return float(values[int(rng.integers(len(values)))])


def sample_task(config: Mapping[str, Any], rng: np.random.Generator) -> Task:
    """Draw one task from a validated config (incline first, then heading)."""
    incline = _draw(config["incline"], rng)
    heading = _draw(config["heading"], rng)
    return Task.make(FAMILY, incline=incline, heading=heading)


def sweep_tasks(config: Optional[Mapping[str, Any]] = None) -> list[Task]:
    """The evaluation grid ``config["sweep"]`` as tasks (default: the shipped YAML)."""
    cfg = load_family_config() if config is None else validate_family_config(config)
    sw = cfg["sweep"]
    return [Task.make(FAMILY, incline=i, heading=sw["heading"]) for i in sw["incline"]]


# -- reward terms (each returns a plain float) -----------------------------------------------
def forward_reward(x_before: float, x_after: float, dt: float) -> float:
    """Mean centre-of-mass velocity along the heading over one step (m/s)."""
    return (x_after - x_before) / dt


def ctrl_cost(action: np.ndarray, weight: float) -> float:
    """Actuation cost (positive): ``weight * sum(a^2)`` for a 1-d float64 action."""
    return weight * _mju_dot(action, action)


# -- model loading and the resting pose ------------------------------------------------------
_mju_dot = mujoco.mju_dot
_mj_step, _mj_step1, _mj_step2 = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2
_F64 = np.dtype(np.float64)
_W = mujoco.mjtWarning
_DIVERGED = (int(_W.mjWARN_BADQPOS), int(_W.mjWARN_BADQVEL), int(_W.mjWARN_BADQACC))
#: Sensors are switched off for the substeps whose readings nobody reads (every one but the
#: last of a control step); they feed nothing back into the physics, so the trajectory is
#: bitwise the same (tested) at about 8 % less cost (benchmarks/tensegrity_cost_breakdown.py)
_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_clip_ufunc = getattr(getattr(np, "_core", None), "umath", None)
_clip_ufunc = getattr(_clip_ufunc, "clip", None) or np.clip


class TensegrityLayout:
    """Indices of the robot's elements in a compiled model (resolved once, by name).

    Attributes: ``cables`` (actuator names without the ``cable_`` prefix, actuator order),
    ``ctrl_mid``/``ctrl_half`` (rest-length range centre and half-width per actuator, m),
    ``len_idx``/``pos_idx``/``vel_idx`` (sensordata indices of the cable lengths, end
    positions, end velocities), ``bar_qpos``/``bar_qvel`` (qpos / qvel address of each strut's
    free joint), ``cap_radius`` (m), ``bar_length`` (m, end-cap centre to centre).
    """

    def __init__(self, physics: Physics, source: str = "model") -> None:
        m = physics.model
        try:
            act = physics.names("actuator")
            if len(act) != 24 or not all(n.startswith("cable_") for n in act):
                raise MJCFError(f"{source}: needs 24 actuators named cable_<end>_<end>, "
                                f"found {len(act)}: {act[:4]}...")
            self.cables = tuple(n[len("cable_"):] for n in act)
            self.len_idx = physics.sensor_indices([f"len_{c}" for c in self.cables])
            self.pos_idx = physics.sensor_indices([f"pos_{e}" for e in ENDS])
            self.vel_idx = physics.sensor_indices([f"vel_{e}" for e in ENDS])
            joints = [physics.id("joint", f"bar_{b}") for b in BARS]
            caps = [physics.id("geom", f"cap_{e}") for e in ENDS]
            end_sites = [physics.id("site", f"end_{e}") for e in ENDS]
        except KeyError as exc:
            raise MJCFError(f"{source} lacks a required element ({exc}); a tensegrity model "
                            f"needs free joints bar_<b> for b in {', '.join(BARS)}, geoms "
                            "cap_<end> and sites end_<end> for the 12 ends, actuators "
                            "cable_<cable> and sensors len_<cable>, pos_<end>, vel_<end>"
                            ) from None
        for j in joints:
            if int(m.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_FREE):
                raise MJCFError(f"{source}: joint {physics.names('joint')[j]!r} must be free")
        if not m.actuator_ctrllimited.all():
            raise MJCFError(f"{source}: every cable actuator needs ctrlrange (rest-length range)")
        lo, hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
        self.ctrl_mid = 0.5 * (lo + hi)
        self.ctrl_half = 0.5 * (hi - lo)
        self.bar_qpos = np.array([int(m.jnt_qposadr[j]) for j in joints])
        self.bar_qvel = np.array([int(m.jnt_dofadr[j]) for j in joints])
        self.cap_radius = float(m.geom_size[caps[0], 0])
        site_z = m.site_pos[end_sites, 2]
        self.bar_length = float(site_z[1] - site_z[0])


def _contiguous(idx: np.ndarray):
    """A slice equal to ``idx`` when it is a contiguous ascending run, else ``idx``."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


_REST_CACHE: dict[tuple, tuple[np.ndarray, float]] = {}


def rest_pose(physics: Physics, layout: TensegrityLayout,
              key: Optional[tuple] = None) -> tuple[np.ndarray, float]:
    """The resting qpos on level ground (centre of mass at x = y = 0) and its lowest cap height.

    Found by letting the model's initial pose settle for :data:`SETTLE_SECONDS` under neutral
    actions (mid rest lengths) and vertical gravity; cached under ``key`` (e.g. the file path
    and modification time). Leaves ``physics`` reset.
    """
    if key is not None and key in _REST_CACHE:
        q, z = _REST_CACHE[key]
        return q.copy(), z
    m, d = physics.model, physics.data
    gravity = m.opt.gravity.copy()
    mujoco.mj_resetData(m, d)
    m.opt.gravity[:] = (0.0, 0.0, -GRAVITY)
    d.ctrl[:] = layout.ctrl_mid
    mujoco.mj_step(m, d, nstep=max(1, int(round(SETTLE_SECONDS / m.opt.timestep))))
    mujoco.mj_forward(m, d)
    q = d.qpos.copy()
    pos = d.sensordata[layout.pos_idx].reshape(12, 3)
    com = pos.mean(axis=0)
    for a in layout.bar_qpos:
        q[a:a + 2] -= com[:2]
    z = float(pos[:, 2].min())
    m.opt.gravity[:] = gravity
    mujoco.mj_resetData(m, d)
    if not np.isfinite(q).all():
        raise MJCFError("the tensegrity model does not come to rest (non-finite state)")
    if key is not None:
        _REST_CACHE[key] = (q.copy(), z)
    return q, z


def load_physics(model_path: Optional[str | os.PathLike] = None) -> Physics:
    """Compile the tensegrity MJCF (None: the shipped file).

    Missing file: FileNotFoundError; malformed: :class:`~aedist_ros.sim.physics.MJCFError`.
    """
    return Physics.from_xml_path(DEFAULT_MODEL_PATH if model_path is None else model_path)


# -- environment -----------------------------------------------------------------------------
class TensegrityEnv(TaskEnv):
    """The 6-bar tensegrity on an incline: Gymnasium environment of ``tensegrity_incline``.

    See the module docstring for the task, reward, action and observation layout.

    Parameters
    ----------
    family:
        Task family; only ``"tensegrity_incline"``. When ``task`` is given its family is used.
    task:
        Initial task (a :class:`~aedist_ros.sim.base.Task` or its dict); None: incline 0,
        heading 0 (level ground).
    horizon:
        Episode length in environment steps; ``truncated`` is True at step ``horizon``
        (200 = 10 s at the default 20 Hz control).
    frame_skip:
        MuJoCo steps per environment step (40; with the model's 1.25 ms timestep one action lasts
        50 ms, 20 Hz control).
    ctrl_cost_weight:
        Weight of the actuation cost ``sum(a^2)`` (0.5e-2).
    model_path:
        MJCF file (None: the shipped ``mjcf/tensegrity_6bar.xml``). A missing file raises
        FileNotFoundError, a malformed one or one lacking the robot's named elements
        :class:`~aedist_ros.sim.physics.MJCFError`.
    render_mode:
        None or ``"rgb_array"`` (needs an OpenGL backend: ``MUJOCO_GL=egl`` or ``osmesa``).
    seed:
        Seeds the reset noise and the task sampler (None: OS entropy); ``reset(seed=)`` reseeds
        the reset noise only.
    reset_noise_scale:
        Initial-state noise ``s`` (0.005): strut centres move by U(-s, s) m per axis, velocities
        are drawn from U(-s, s) m/s or rad/s.
    task_config:
        Task distribution for ``sample_tasks``: a mapping like :func:`load_family_config`'s result
        or a YAML path; None reads ``params/tasks/tensegrity.yaml``. Exposed as
        ``family_config``.
    """

    families = FAMILIES
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, family: Optional[str] = FAMILY, task: Optional[Task] = None,
                 horizon: int = HORIZON, frame_skip: int = FRAME_SKIP,
                 ctrl_cost_weight: float = CTRL_COST_WEIGHT,
                 model_path: Optional[str | os.PathLike] = None,
                 render_mode: Optional[str] = None, seed: Optional[int] = None,
                 reset_noise_scale: float = RESET_NOISE_SCALE,
                 task_config: Optional[Mapping[str, Any] | str | os.PathLike] = None) -> None:
        self.horizon = check_positive_int("horizon", horizon)
        self.frame_skip = check_positive_int("frame_skip", frame_skip)
        self.ctrl_cost_weight = check_weight("ctrl_cost_weight", ctrl_cost_weight)
        self.reset_noise_scale = check_weight("reset_noise_scale", reset_noise_scale)
        self.check_render_mode(render_mode)
        self.family_config = family_config_arg(task_config, validate_family_config,
                                               load_family_config)
        make_rng(seed)  # validates the seed (non-negative integer or None)
        seeds = spawn_seeds(seed, 2)  # independent streams: reset noise, task sampling
        self.render_mode = render_mode

        self.model_path = Path(DEFAULT_MODEL_PATH if model_path is None else model_path)
        self.physics = Physics.from_xml_path(self.model_path)
        self.layout = TensegrityLayout(self.physics, source=str(self.model_path))
        st = os.stat(self.model_path)
        self._rest_qpos, self._rest_zmin = rest_pose(
            self.physics, self.layout,
            key=(str(self.model_path.resolve()), st.st_mtime_ns, st.st_size))
        self._setup()
        self.dt = self.physics.timestep * self.frame_skip  # seconds per environment step
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.dt))}
        self._renderer = None
        self._camera = None

        super().__init__(family=family, task=task)
        self._task_rng = make_rng(seeds[1])
        self._np_random = make_rng(seeds[0])  # gymnasium's Env.np_random (reset noise)
        self._t = -1  # -1: not reset yet

    @property
    def task_config(self) -> dict[str, Any]:
        """Alias of ``family_config`` (the name the Ant environment uses)."""
        return self.family_config

    # -- set-up ------------------------------------------------------------------------------
    def _setup(self) -> None:
        lay = self.layout
        m, d = self.physics.model, self.physics.data
        self._model, self._data = m, d
        self._ctrl = d.ctrl  # view, valid for d's life
        sd = d.sensordata
        self._pi, self._vi, self._li = lay.pos_idx, lay.vel_idx, lay.len_idx
        pv = _contiguous(np.concatenate([lay.pos_idx, lay.vel_idx]))
        li = _contiguous(lay.len_idx)
        # views into MjData memory (valid for d's life): the 12 end positions followed by the 12
        # end velocities as one (2, 12, 3) block, and the cable lengths; read in place, no
        # gather, when the model lays its sensors out like the shipped one
        self._PV = sd[pv].reshape(2, 12, 3) if isinstance(pv, slice) else None
        self._L = sd[li] if isinstance(li, slice) else None
        self._mid = lay.ctrl_mid
        self._half = lay.ctrl_half
        self._abuf = np.empty(24)
        self._obs = np.empty(100)
        self._obs_pv = self._obs[4:76].reshape(2, 12, 3)  # relative positions, velocities
        self._obs_pv2 = self._obs[4:76].reshape(24, 3)
        self._tmp = np.empty((2, 12, 3))
        self._tmp2 = self._tmp.reshape(24, 3)
        self._means = np.zeros((2, 3))  # centre-of-mass position and velocity, world frame
        self._means_b = self._means[:, None, :]
        self._com = self._means[0]
        self._x_fwd = 0.0
        self._heading = 0.0
        self._cos, self._sin = 1.0, 0.0
        self._rot = None  # world -> task frame (3, 3) for v @ rot; None for heading 0
        # live views of MuJoCo's bad qpos / qvel / qacc warning counters (MuJoCo resets the
        # state when it diverges; a changed count marks the step)
        self._warns = tuple(d.warning[i] for i in _DIVERGED)

        names = ["com_z", "com_vx", "com_vy", "com_vz"]
        names += [f"pos_{e}_{a}" for e in ENDS for a in AXES]
        names += [f"vel_{e}_{a}" for e in ENDS for a in AXES]
        names += [f"len_{c}" for c in lay.cables]
        self.obs_names = tuple(names)
        self.action_names = tuple(f"cable_{c}" for c in lay.cables)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(24,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(100,), dtype=np.float64)

    # -- tasks -------------------------------------------------------------------------------
    def default_task(self) -> Task:
        """Level ground, heading 0."""
        return Task.make(FAMILY, incline=0.0, heading=0.0)

    def _sample_task(self, rng: np.random.Generator) -> Task:
        return sample_task(self.family_config, rng)

    def set_task(self, task: Task | Mapping[str, Any]) -> None:
        """Switch to ``task`` at the next reset; stored normalised (heading filled in, floats)."""
        if isinstance(task, Mapping):
            task = Task.from_dict(task)
        if isinstance(task, Task) and task.family == FAMILY:
            incline, heading = check_task_params(task.p)
            task = Task.make(FAMILY, incline=incline, heading=heading)
        super().set_task(task)

    def _apply_task(self, task: Task) -> None:
        self._pending = check_task_params(task.p)  # (incline, heading), used at the next reset

    @property
    def incline(self) -> float:
        """Incline (degrees) of the running episode (or of the pending task before a reset)."""
        return self._active[0] if self._t >= 0 else self._pending[0]

    @property
    def heading(self) -> float:
        """Heading (degrees) of the running episode (or of the pending task before a reset)."""
        return self._active[1] if self._t >= 0 else self._pending[1]

    @property
    def bar_length(self) -> float:
        """Strut length (m, end-cap centre to centre)."""
        return self.layout.bar_length

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode of the current task (``options={"task": task}`` switches first)."""
        super().reset(seed=seed)
        self.apply_reset_options(options)
        incline, heading = self._active = self._pending
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        m.opt.gravity[:] = gravity_vector(incline, heading)
        h = math.radians(heading)
        self._heading = h
        c, s = math.cos(h), math.sin(h)
        self._cos, self._sin = c, s
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # v_task = v_world @ rot
        self._rot = None if heading == 0.0 else rot
        qz = np.array([math.cos(h / 2), 0.0, 0.0, math.sin(h / 2)])
        q = self._rest_qpos.copy()
        rng = self.np_random
        ns = self.reset_noise_scale
        quat = np.empty(4)
        for a in self.layout.bar_qpos:
            x, y = q[a], q[a + 1]
            q[a], q[a + 1] = c * x - s * y, s * x + c * y
            mujoco.mju_mulQuat(quat, qz, q[a + 3:a + 7])
            q[a + 3:a + 7] = quat
        # noise drawn in the task frame (and turned with the heading), so that every heading
        # starts from the same state in the task frame; free-joint angular velocities are in
        # the strut's own frame and need no turning
        dq = rng.uniform(-ns, ns, size=(len(self.layout.bar_qpos), 3))
        dv = rng.uniform(-ns, ns, size=m.nv)
        for k, (a, v) in enumerate(zip(self.layout.bar_qpos, self.layout.bar_qvel)):
            x, y, z = dq[k]
            q[a] += c * x - s * y
            q[a + 1] += s * x + c * y
            q[a + 2] += z
            x, y = dv[v], dv[v + 1]
            dv[v], dv[v + 1] = c * x - s * y, s * x + c * y
        d.qpos[:] = q
        d.qvel[:] = dv
        d.ctrl[:] = self._mid
        mujoco.mj_forward(m, d)
        zmin = float(d.sensordata[self._pi[2::3]].min())
        for a in self.layout.bar_qpos:
            d.qpos[a + 2] += self._rest_zmin - zmin
        mujoco.mj_forward(m, d)  # sensors now describe the initial state
        self._warn0 = self._warn_count()
        self._t = 0
        return self._observe(), {"task": self.task.name}

    def _observe(self) -> np.ndarray:
        """Fill the observation buffer from the sensors; return a copy."""
        PV, L = self._PV, self._L
        if PV is None or L is None:
            sd = self._data.sensordata
            PV = np.concatenate([sd[self._pi], sd[self._vi]]).reshape(2, 12, 3)
            L = sd[self._li]
        obs, means = self._obs, self._means
        np.add.reduce(PV, axis=1, out=means)
        np.multiply(means, 1.0 / 12.0, out=means)
        rot = self._rot
        if rot is None:  # heading 0: the task frame is the world frame
            np.subtract(PV, self._means_b, out=self._obs_pv)
            self._x_fwd = means[0, 0]
            obs[1:4] = means[1]
        else:  # turn world x-y into the task frame
            np.subtract(PV, self._means_b, out=self._tmp)
            np.dot(self._tmp2, rot, out=self._obs_pv2)
            c, s = self._cos, self._sin
            vx, vy = means[1, 0], means[1, 1]
            self._x_fwd = c * means[0, 0] + s * means[0, 1]
            obs[1] = c * vx + s * vy
            obs[2] = c * vy - s * vx
            obs[3] = means[1, 2]
        obs[0] = means[0, 2]
        obs[76:100] = L
        return obs.copy()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` (24 values in [-1, 1] -> rest lengths) for ``frame_skip`` steps.

        The hot path: no name lookups; sensors are read in place. The MuJoCo steps are split as
        ``mj_step2, mj_step x (frame_skip - 1), mj_step1`` (the same arithmetic as
        ``frame_skip`` calls of ``mj_step``) so the sensors describe the state after the step,
        not the one before the last substep; the middle substeps run without sensors (nothing
        reads them there).
        """
        if self._t < 0:
            raise RuntimeError("TensegrityEnv.step() called before reset(); call reset() first")
        a = action
        if type(a) is not np.ndarray or a.dtype is not _F64:
            a = np.asarray(a, dtype=np.float64)
        if a.shape != (24,):
            raise ValueError(f"action must have shape (24,), got {a.shape}")
        c_ctrl = ctrl_cost(a, self.ctrl_cost_weight) if a.flags.c_contiguous else \
            ctrl_cost(np.ascontiguousarray(a), self.ctrl_cost_weight)
        if not math.isfinite(c_ctrl):
            self._reject_action(a)
        ab = _clip_ufunc(a, -1.0, 1.0, out=self._abuf)
        ctrl = self._ctrl
        np.multiply(ab, self._half, out=ctrl)
        ctrl += self._mid
        m, d = self._model, self._data
        x0 = self._x_fwd
        _mj_step2(m, d)
        if self.frame_skip > 1:
            opt = m.opt
            flags = opt.disableflags
            opt.disableflags = flags | _SENSOR_OFF
            try:
                _mj_step(m, d, self.frame_skip - 1)
            finally:
                opt.disableflags = flags
        _mj_step1(m, d)
        obs = self._observe()
        reward, info = reward_info({"forward": forward_reward(x0, self._x_fwd, self.dt),
                                    "ctrl_cost": -c_ctrl})
        t = self._t = self._t + 1
        diverged = self._warn_count() != self._warn0
        if diverged:
            info["sim_diverged"] = True
        return obs, reward, diverged, t >= self.horizon, info

    def _warn_count(self) -> int:
        w0, w1, w2 = self._warns
        return w0.number + w1.number + w2.number

    def _reject_action(self, a: np.ndarray) -> None:
        self.check_action(a)  # raises for NaN / inf entries, naming how many
        raise ValueError("action entries are finite but so large that sum(a^2) overflows; "
                         "actions must be finite (entries beyond [-1, 1] are clipped)")

    # -- extras ------------------------------------------------------------------------------
    def com(self) -> np.ndarray:
        """Centre of mass in the world frame (m), from the latest observation."""
        return self._com.copy()

    def com_forward(self) -> float:
        """Centre-of-mass coordinate along the heading (m), the quantity ``forward`` uses."""
        return float(self._x_fwd)

    def end_positions(self) -> np.ndarray:
        """The 12 end-cap centres, world frame (12, 3), order :data:`ENDS` (copy)."""
        return self._data.sensordata[self._pi].reshape(12, 3).copy()

    def rest_lengths(self) -> np.ndarray:
        """Commanded cable rest lengths (m), actuator order (copy)."""
        return self._ctrl.copy()

    def render(self) -> Optional[np.ndarray]:
        """An RGB frame (H, W, 3) uint8 from a camera tracking the robot ("rgb_array" mode)."""
        if self.render_mode is None:
            return None
        from aedist_ros.sim import render as _render
        if self._renderer is None:
            self._renderer, self._camera = _render.make_renderer(self._model, 480, 480)
        return _render.render_frame(self._renderer, self._camera, self._data,
                                    self._pending[0] if self._t < 0 else self._active[0],
                                    self.heading)

    def close(self) -> None:
        """Release the renderer (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
