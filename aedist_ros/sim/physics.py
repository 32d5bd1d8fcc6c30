"""The only place that indexes MuJoCo by name (dm_control style).

Tasks and environments read and write the simulation through :class:`Physics`; they never
call ``mj_name2id`` themselves. Methods may be added here; existing ones keep their meaning.
"""
from __future__ import annotations

import os
from functools import lru_cache
from typing import Optional

import mujoco
import numpy as np

_OBJ = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "tendon": mujoco.mjtObj.mjOBJ_TENDON,
}


class MJCFError(ValueError):
    """A missing or malformed MJCF file."""


class Physics:
    """A MuJoCo model + data pair with name-based accessors."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self._id = lru_cache(maxsize=None)(self._lookup)

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_xml_string(cls, xml: str, assets: Optional[dict] = None) -> "Physics":
        """Compile an MJCF string; a malformed file raises :class:`MJCFError`."""
        try:
            model = mujoco.MjModel.from_xml_string(xml, assets or {})
        except ValueError as exc:
            raise MJCFError(f"malformed MJCF: {exc}") from None
        return cls(model)

    @classmethod
    def from_xml_path(cls, path: str | os.PathLike) -> "Physics":
        """Compile an MJCF file; a missing file raises FileNotFoundError, a bad one MJCFError."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"MJCF file not found: {path}")
        try:
            model = mujoco.MjModel.from_xml_path(path)
        except ValueError as exc:
            raise MJCFError(f"malformed MJCF file {path}: {exc}") from None
        return cls(model)

    # -- names -------------------------------------------------------------------------------
    def _lookup(self, kind: str, name: str) -> int:
        if kind not in _OBJ:
            raise ValueError(f"unknown MuJoCo object kind {kind!r}; allowed: {', '.join(_OBJ)}")
        idx = mujoco.mj_name2id(self.model, _OBJ[kind], name)
        if idx < 0:
            raise KeyError(f"no {kind} named {name!r} in the model")
        return idx

    def id(self, kind: str, name: str) -> int:
        """Index of the ``kind`` object called ``name`` (KeyError if absent)."""
        return self._id(kind, name)

    def names(self, kind: str) -> list[str]:
        """Names of every object of ``kind``, in index order."""
        count = {
            "body": self.model.nbody, "joint": self.model.njnt, "geom": self.model.ngeom,
            "site": self.model.nsite, "sensor": self.model.nsensor,
            "actuator": self.model.nu, "tendon": self.model.ntendon,
        }[kind]
        return [mujoco.mj_id2name(self.model, _OBJ[kind], i) or "" for i in range(count)]

    # -- reads -------------------------------------------------------------------------------
    def body_xpos(self, name: str) -> np.ndarray:
        """World position of a body (copy)."""
        return self.data.xpos[self.id("body", name)].copy()

    def body_xquat(self, name: str) -> np.ndarray:
        """World orientation quaternion (w, x, y, z) of a body (copy)."""
        return self.data.xquat[self.id("body", name)].copy()

    def site_xpos(self, name: str) -> np.ndarray:
        """World position of a site (copy)."""
        return self.data.site_xpos[self.id("site", name)].copy()

    def sensor(self, name: str) -> np.ndarray:
        """Reading of a named sensor (copy)."""
        i = self.id("sensor", name)
        adr, dim = self.model.sensor_adr[i], self.model.sensor_dim[i]
        return self.data.sensordata[adr:adr + dim].copy()

    def sensor_indices(self, names: list[str] | tuple[str, ...]) -> np.ndarray:
        """Indices into ``data.sensordata`` of the named sensors' readings, concatenated in order.

        Resolve once and read ``data.sensordata[idx]`` (or a slice, when contiguous) on hot
        paths. KeyError names a missing sensor.
        """
        parts = []
        for name in names:
            i = self.id("sensor", name)
            adr, dim = int(self.model.sensor_adr[i]), int(self.model.sensor_dim[i])
            parts.append(np.arange(adr, adr + dim))
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)

    def tendon_length(self, name: str) -> float:
        """Current length of a tendon."""
        return float(self.data.ten_length[self.id("tendon", name)])

    def joint_qpos(self, name: str) -> np.ndarray:
        """Generalised position slice of a joint (copy)."""
        j = self.id("joint", name)
        start = self.model.jnt_qposadr[j]
        width = {0: 7, 1: 4, 2: 1, 3: 1}[int(self.model.jnt_type[j])]
        return self.data.qpos[start:start + width].copy()

    def joint_qvel(self, name: str) -> np.ndarray:
        """Generalised velocity slice of a joint (copy)."""
        j = self.id("joint", name)
        start = self.model.jnt_dofadr[j]
        width = {0: 6, 1: 3, 2: 1, 3: 1}[int(self.model.jnt_type[j])]
        return self.data.qvel[start:start + width].copy()

    @property
    def time(self) -> float:
        """Simulated time in seconds."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Integrator timestep in seconds."""
        return float(self.model.opt.timestep)

    # -- writes ------------------------------------------------------------------------------
    def reset(self, keyframe: Optional[int] = None) -> None:
        """Reset data to the model defaults (or a keyframe) and run forward kinematics."""
        if keyframe is None:
            mujoco.mj_resetData(self.model, self.data)
        else:
            mujoco.mj_resetDataKeyframe(self.model, self.data, keyframe)
        mujoco.mj_forward(self.model, self.data)

    def forward(self) -> None:
        """Recompute derived quantities (positions, sensors) without stepping."""
        mujoco.mj_forward(self.model, self.data)

    def step(self, ctrl: Optional[np.ndarray] = None, n_substeps: int = 1) -> None:
        """Set controls (if given) and advance ``n_substeps`` integrator steps."""
        if ctrl is not None:
            self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_substeps)

    def get_state(self) -> np.ndarray:
        """Full physics state (time, qpos, qvel, act, ...) as a flat array."""
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state from :meth:`get_state` and run forward kinematics."""
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=np.float64), spec)
        mujoco.mj_forward(self.model, self.data)
