"""The one codec between graph messages and arrays.

All graph payloads are ``std_msgs/Float64MultiArray`` so that any generic ROS 2 tool can decode
them. ``layout.dim`` holds exactly one dimension whose ``size`` is the length of ``data`` and
whose ``label`` is a self-describing header::

    aedist/<kind>/<version>;key=value;key=value...

and ``data`` starts with a fixed numeric header per kind (see :data:`HEADERS`) followed by the
vectors. Example, a tensegrity transition::

    label = "aedist/transition/1;task=incline_10;policy=meta;s=100;a=24"
    data  = [episode, step, sim_time, reward, done, s(100), a(24), s_next(100)]

The functions here work on rclpy messages and on any object with the same attributes
(``mcap_ros2`` decoded messages, rosbags messages), so the offline tools stay ROS-free: only
:func:`to_msg` imports ``std_msgs``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from aedist_ros.ros.topics import check_task_id

VERSION = 1
#: numeric header fields at the start of ``data``, per kind
HEADERS = {
    "observation": ("episode", "step", "sim_time", "reward", "done"),
    "action": ("episode", "step"),
    "transition": ("episode", "step", "sim_time", "reward", "done"),
    "reward": ("episode", "step", "total"),
    "episode_return": ("episode", "return", "length"),
    "tasks": (),
}
POLICY_TAGS = ("meta", "adapted", "expert", "scripted", "random", "fallback", "free", "unknown")


class CodecError(ValueError):
    """A message that does not follow the layout above (what was wrong is in the text)."""


#: ``Observation.done`` values: the episode goes on (an action is expected), or it ended here
RUNNING, TERMINATED, TRUNCATED = 0, 1, 2


@dataclass
class Observation:
    """The state of ``task`` at ``step`` of ``episode`` with the reward of the step that led
    here (0 at a reset) and ``done``: RUNNING (an action is expected), TERMINATED or
    TRUNCATED (the episode's final state; no action is expected). A policy can learn from the
    observation stream alone: (obs_k, its action a_k, reward and state of observation k+1)."""

    task: str
    episode: int
    step: int
    sim_time: float
    obs: np.ndarray
    reward: float = 0.0
    done: int = RUNNING


@dataclass
class Action:
    task: str
    episode: int
    step: int
    action: np.ndarray
    policy: str = "meta"


@dataclass
class Transition:
    task: str
    episode: int
    step: int
    sim_time: float
    reward: float
    done: bool
    s: np.ndarray
    a: np.ndarray
    s_next: np.ndarray
    policy: str = "unknown"


@dataclass
class RewardTerms:
    task: str
    episode: int
    step: int
    total: float
    terms: dict = field(default_factory=dict)


@dataclass
class EpisodeReturn:
    task: str
    episode: int
    ret: float
    length: int
    policy: str = "unknown"


@dataclass
class TaskList:
    """The tasks one sim hosts, in order, with each task's (state, action) dimensions. Wire
    form: label ``aedist/tasks/1;ids=a,b,c``, data ``[s_a, a_a, s_b, a_b, ...]``."""

    ids: list
    dims: list


# -- labels -----------------------------------------------------------------------------------
def make_label(kind: str, **fields: Any) -> str:
    """``aedist/<kind>/1;k=v;...`` (values must not contain ';' or '=')."""
    if kind not in HEADERS:
        raise ValueError(f"unknown payload kind {kind!r}; allowed: {', '.join(HEADERS)}")
    parts = [f"aedist/{kind}/{VERSION}"]
    for key, value in fields.items():
        text = str(value)
        if ";" in text or "=" in text:
            raise ValueError(f"label field {key}={text!r} must not contain ';' or '='")
        parts.append(f"{key}={text}")
    return ";".join(parts)


def parse_label(label: str) -> tuple[str, dict[str, str]]:
    """Inverse of :func:`make_label`: ``(kind, fields)``; CodecError if malformed."""
    if not isinstance(label, str) or not label.startswith("aedist/"):
        raise CodecError(f"label {label!r} does not start with 'aedist/<kind>/<version>'")
    head, *rest = label.split(";")
    bits = head.split("/")
    if len(bits) != 3 or bits[1] not in HEADERS:
        raise CodecError(f"label head {head!r}: expected aedist/<kind>/<version> with kind in "
                         f"{', '.join(HEADERS)}")
    if bits[2] != str(VERSION):
        raise CodecError(f"label {head!r}: version {bits[2]} unsupported (this codec reads "
                         f"version {VERSION})")
    fields = {}
    for item in rest:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CodecError(f"label field {item!r} is not key=value")
        fields[key] = value
    return bits[1], fields


# -- generic (de)construction -----------------------------------------------------------------
def _payload(msg: Any) -> tuple[str, dict[str, str], np.ndarray]:
    try:
        dims = msg.layout.dim
        data = np.asarray(msg.data, dtype=np.float64)
    except AttributeError:
        raise CodecError(f"expected a Float64MultiArray-like message, got "
                         f"{type(msg).__name__}") from None
    if len(dims) != 1:
        raise CodecError(f"layout must have exactly 1 dimension, got {len(dims)}")
    kind, fields = parse_label(dims[0].label)
    if int(dims[0].size) != data.size:
        raise CodecError(f"layout size {dims[0].size} != data length {data.size}")
    return kind, fields, data


def _int_field(fields: dict, key: str) -> int:
    try:
        value = int(fields[key])
    except (KeyError, ValueError):
        raise CodecError(f"label needs an integer field {key!r}, got {fields.get(key)!r}") \
            from None
    if value < 0:
        raise CodecError(f"label field {key} must be >= 0, got {value}")
    return value


def _split(data: np.ndarray, kind: str, sizes: Sequence[int]) -> list[np.ndarray]:
    nh = len(HEADERS[kind])
    expect = nh + int(sum(sizes))
    if data.size != expect:
        raise CodecError(f"{kind}: data length {data.size} != header {nh} + vectors "
                         f"{list(sizes)} = {expect}")
    if not np.all(np.isfinite(data)):
        raise CodecError(f"{kind}: {int((~np.isfinite(data)).sum())} non-finite values")
    out = [data[:nh]]
    start = nh
    for n in sizes:
        out.append(data[start:start + n])
        start += n
    return out


def _expect(kind: str, got: str) -> None:
    if got != kind:
        raise CodecError(f"expected a {kind} payload, got {got}")


def _task(fields: dict) -> str:
    try:
        return check_task_id(fields.get("task", ""))
    except ValueError as exc:
        raise CodecError(str(exc)) from None


# -- encoders: (label, data) pairs ------------------------------------------------------------
def encode_observation(o: Observation) -> tuple[str, np.ndarray]:
    obs = np.asarray(o.obs, dtype=np.float64).ravel()
    return (make_label("observation", task=check_task_id(o.task), s=obs.size),
            np.concatenate(([o.episode, o.step, o.sim_time, o.reward, o.done], obs)))


def encode_action(a: Action) -> tuple[str, np.ndarray]:
    act = np.asarray(a.action, dtype=np.float64).ravel()
    return (make_label("action", task=check_task_id(a.task), policy=a.policy, a=act.size),
            np.concatenate(([a.episode, a.step], act)))


def encode_transition(t: Transition) -> tuple[str, np.ndarray]:
    s = np.asarray(t.s, dtype=np.float64).ravel()
    a = np.asarray(t.a, dtype=np.float64).ravel()
    s2 = np.asarray(t.s_next, dtype=np.float64).ravel()
    if s.size != s2.size:
        raise ValueError(f"s has {s.size} dims but s_next has {s2.size}")
    label = make_label("transition", task=check_task_id(t.task), policy=t.policy, s=s.size,
                       a=a.size)
    head = [t.episode, t.step, t.sim_time, t.reward, 1.0 if t.done else 0.0]
    return label, np.concatenate((head, s, a, s2))


def encode_reward(r: RewardTerms) -> tuple[str, np.ndarray]:
    names = list(r.terms)
    label = make_label("reward", task=check_task_id(r.task), terms=",".join(names))
    return label, np.array([r.episode, r.step, r.total, *[r.terms[k] for k in names]], float)


def encode_episode_return(e: EpisodeReturn) -> tuple[str, np.ndarray]:
    return (make_label("episode_return", task=check_task_id(e.task), policy=e.policy),
            np.array([e.episode, e.ret, e.length], dtype=np.float64))


def encode_task_list(t: TaskList) -> tuple[str, np.ndarray]:
    ids = [check_task_id(i) for i in t.ids]
    if len(ids) != len(t.dims) or len(set(ids)) != len(ids):
        raise ValueError(f"task list needs unique ids and one (s, a) pair per id, got "
                         f"{ids} and {t.dims}")
    return (make_label("tasks", ids=",".join(ids)),
            np.array([float(v) for d in t.dims for v in d], dtype=np.float64))


# -- decoders ---------------------------------------------------------------------------------
def decode_observation(msg: Any) -> Observation:
    kind, f, data = _payload(msg)
    _expect("observation", kind)
    head, obs = _split(data, kind, [_int_field(f, "s")])
    done = int(head[4])
    if done not in (RUNNING, TERMINATED, TRUNCATED):
        raise CodecError(f"observation done flag must be 0, 1 or 2, got {head[4]!r}")
    return Observation(_task(f), int(head[0]), int(head[1]), float(head[2]), obs.copy(),
                       float(head[3]), done)


def decode_action(msg: Any) -> Action:
    kind, f, data = _payload(msg)
    _expect("action", kind)
    head, act = _split(data, kind, [_int_field(f, "a")])
    return Action(_task(f), int(head[0]), int(head[1]), act.copy(), f.get("policy", "unknown"))


def decode_transition(msg: Any) -> Transition:
    kind, f, data = _payload(msg)
    _expect("transition", kind)
    ds, da = _int_field(f, "s"), _int_field(f, "a")
    head, s, a, s2 = _split(data, kind, [ds, da, ds])
    return Transition(_task(f), int(head[0]), int(head[1]), float(head[2]), float(head[3]),
                      bool(head[4] > 0.5), s.copy(), a.copy(), s2.copy(),
                      f.get("policy", "unknown"))


def decode_reward(msg: Any) -> RewardTerms:
    kind, f, data = _payload(msg)
    _expect("reward", kind)
    names = [n for n in f.get("terms", "").split(",") if n]
    head, vals = _split(data, kind, [len(names)])
    return RewardTerms(_task(f), int(head[0]), int(head[1]), float(head[2]),
                       dict(zip(names, map(float, vals))))


def decode_episode_return(msg: Any) -> EpisodeReturn:
    kind, f, data = _payload(msg)
    _expect("episode_return", kind)
    head, = _split(data, kind, [])
    return EpisodeReturn(_task(f), int(head[0]), float(head[1]), int(head[2]),
                         f.get("policy", "unknown"))


def decode_task_list(msg: Any) -> TaskList:
    kind, f, data = _payload(msg)
    _expect("tasks", kind)
    ids = [i for i in f.get("ids", "").split(",") if i]
    try:
        ids = [check_task_id(i) for i in ids]
    except ValueError as exc:
        raise CodecError(str(exc)) from None
    if not ids or len(set(ids)) != len(ids):
        raise CodecError(f"task list: ids must be a non-empty list of unique task ids, got "
                         f"{f.get('ids', '')!r}")
    head, dims = _split(data, kind, [2 * len(ids)])
    if np.any(dims < 0) or np.any(dims != np.round(dims)):
        raise CodecError(f"task list: dimensions must be non-negative integers, got {dims}")
    pairs = [(int(dims[2 * k]), int(dims[2 * k + 1])) for k in range(len(ids))]
    return TaskList(ids, pairs)


# -- rclpy message construction ---------------------------------------------------------------
def to_msg(label: str, data: np.ndarray, msg: Optional[Any] = None):
    """Fill (or create) a ``std_msgs/Float64MultiArray`` from ``(label, data)``.

    A ``msg`` filled before (one dimension) is refilled in place, its dimension object kept:
    the same message as a fresh one, without building two message objects per publish (a
    publisher may reuse one message: rclpy serialises it in ``publish``)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    import array

    msg = msg if msg is not None else Float64MultiArray()
    data = np.ascontiguousarray(data, dtype=np.float64)
    dims = msg.layout.dim
    if len(dims) == 1:
        dim = dims[0]
        dim.label = label
        dim.size = dim.stride = data.size
    else:
        msg.layout.dim = [MultiArrayDimension(label=label, size=data.size, stride=data.size)]
    msg.layout.data_offset = 0
    msg.data = array.array("d", data.tobytes())
    return msg


def transitions_to_arrays(items: Sequence[Transition]) -> dict[str, dict[str, np.ndarray]]:
    """Group decoded transitions by task into stacked arrays (s, a, s_next, episode, ...)."""
    groups: dict[str, list[Transition]] = {}
    for t in items:
        groups.setdefault(t.task, []).append(t)
    out = {}
    for task, ts in groups.items():
        out[task] = {
            "s": np.stack([t.s for t in ts]), "a": np.stack([t.a for t in ts]),
            "s_next": np.stack([t.s_next for t in ts]),
            "episode": np.array([t.episode for t in ts], dtype=np.int64),
            "step": np.array([t.step for t in ts], dtype=np.int64),
            "reward": np.array([t.reward for t in ts]),
            "done": np.array([t.done for t in ts], dtype=bool),
            "policy": np.array([t.policy for t in ts]),
        }
    return out
