"""Every node parameter: name, default, description and validation, declared once.

Nodes call :func:`declare` in ``__init__`` (which declares each parameter with its default and
description and installs an on-set callback that validates new values) and :func:`read` to get
a validated dict. ``params/*.yaml`` files configure whole graphs with these names; a test checks
that every key in those files is declared here.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Callable, Optional

from aedist_ros.ros.topics import check_task_id


class ParamError(ValueError):
    """An invalid parameter value (the message names the parameter and what is allowed)."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``check(value)`` returns an error text or None."""

    name: str
    default: Any
    description: str
    check: Optional[Callable[[Any], Optional[str]]] = None


def _one_of(*allowed):
    return lambda v: None if v in allowed else f"must be one of {', '.join(map(str, allowed))}"


def _positive(v):
    return None if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else \
        "must be a positive number"


def _non_negative(v):
    return None if isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 else \
        "must be a non-negative number"


def _task_ids(v):
    try:
        for t in v:
            check_task_id(t)
    except ValueError as exc:
        return str(exc)
    return None if len(set(v)) == len(v) else "task ids must be unique"


def _task_specs(v):
    from aedist_ros.graph_tasks import parse_task_spec
    try:
        for spec in v:
            parse_task_spec(spec)
    except ValueError as exc:
        return str(exc)
    return None


def _convention(v):
    from aedist_ros.sim.conventions import CONVENTIONS
    return None if v == "" or v in CONVENTIONS else \
        f"must be '' (not checked) or one of {', '.join(CONVENTIONS)}"


def _json_object(v):
    try:
        obj = json.loads(v or "{}")
    except json.JSONDecodeError as exc:
        return f"must be a JSON object string ({exc})"
    return None if isinstance(obj, dict) else "must be a JSON object string"


def _existing_file_or_empty(v):
    return None if v == "" or os.path.isfile(v) else f"file not found: {v!r}"


SIM = (
    ParamSpec("task_ids", ["incline_00", "incline_10", "incline_20", "incline_30"],
              "ids of the hosted tasks (letters, digits, '_'); one per entry of task_specs",
              _task_ids),
    ParamSpec("task_specs", ["tensegrity_incline:incline=0", "tensegrity_incline:incline=10",
                             "tensegrity_incline:incline=20", "tensegrity_incline:incline=30"],
              "family:key=value,... per task, e.g. 'ant_direction:direction=-1'", _task_specs),
    ParamSpec("mode", "lockstep", "lockstep: step k+1 only once the action for step k arrived "
              "(deterministic); free: run at real_time_factor with the latest action",
              _one_of("lockstep", "free")),
    ParamSpec("action_timeout_s", 10.0, "lockstep: seconds to wait for an action before the "
              "fallback action is used (and the timeout counter incremented)", _positive),
    ParamSpec("fallback", "zero", "action used on timeout: zero or hold (the last action)",
              _one_of("zero", "hold")),
    ParamSpec("real_time_factor", 1.0, "free mode: simulated seconds per wall second "
              "(0 = as fast as possible)", _non_negative),
    ParamSpec("horizon", 200, "control steps per episode", _positive),
    ParamSpec("max_episodes", 0, "stop stepping after this many episodes per task (0 = never)",
              _non_negative),
    ParamSpec("seed", 0, "seed of task i's environment is seed + 1000 * i + episode",
              _non_negative),
    ParamSpec("env_kwargs", "{}", "JSON object of extra environment constructor arguments",
              _json_object),
    ParamSpec("start_paused", False, "start paused (unpause with the pause service)"),
    ParamSpec("min_subscribers", 0, "lockstep: start once /aedist/observation has a subscriber "
              "(the policy) and /aedist/transition has this many (aedist_node, recorder)",
              _non_negative),
    ParamSpec("start_delay_s", 0.0, "lockstep: extra seconds to wait once subscribers are "
              "there (lets a recorder finish subscribing to every topic)", _non_negative),
)

POLICY = (
    ParamSpec("checkpoint", "", "meta-policy checkpoint from train_maml (required)",
              lambda v: "is required" if not v else _existing_file_or_empty(v)),
    ParamSpec("adapt_after_episodes", 2, "take the inner-loop step(s) for a task after this "
              "many of its episodes (0 = only when the adapt service is called)", _non_negative),
    ParamSpec("adapt_steps", 1, "inner-loop gradient steps per adaptation", _positive),
    ParamSpec("adapt_step_size", 0.1, "inner-loop step size alpha (first step; later steps "
              "use half of it, as in the MAML evaluation protocol)", _positive),
    ParamSpec("deterministic", False, "serve the mean action instead of sampling"),
    ParamSpec("seed", 0, "seed of the action noise (per task: seed + task index)",
              _non_negative),
    ParamSpec("convention", "", "Ant convention of the sim served (project or rllab; '' = not "
              "checked): a checkpoint trained under the other is refused", _convention),
)

AEDIST = (
    ParamSpec("metric", "ae", "transfer metric: ae, vae, recurrent or rbm",
              _one_of("ae", "vae", "recurrent", "rbm")),
    ParamSpec("metric_config", "{}", "JSON object of metric hyperparameters (see "
              "aedist_ros.metric)", _json_object),
    ParamSpec("source", "meta", "training data: a task id, or 'meta' for the meta-policy's "
              "(unadapted) rollouts over every task"),
    ParamSpec("min_source_samples", 500, "train once the source has this many tuples",
              _positive),
    ParamSpec("min_target_samples", 64, "targets with fewer tuples report insufficient data",
              _positive),
    ParamSpec("max_samples_per_task", 20000, "keep at most this many recent tuples per task",
              _positive),
    ParamSpec("score_period_s", 5.0, "seconds between retrain-and-score rounds", _positive),
    ParamSpec("holdout_fraction", 0.25, "fraction of the source's most recent episodes held "
              "out of training; the source's own score uses only them", _non_negative),
    ParamSpec("score_on_timer", True, "retrain and score every score_period_s (else only on "
              "the score_now service)"),
    ParamSpec("seed", 0, "seed of the metric's initialisation and training", _non_negative),
)

RECORDER = (
    ParamSpec("output", "", "bag directory to create (empty: rosbag2_<date-time> here)"),
    ParamSpec("topics", [""], "topics to record; [''] or empty = every discovered topic"),
    ParamSpec("exclude", ["/rosout", "/parameter_events"], "topics never recorded"),
    ParamSpec("discovery_period_s", 0.5, "seconds between topic discovery passes", _positive),
    ParamSpec("max_bag_size", 0, "split the bag after this many bytes (0 = never)",
              _non_negative),
)

NODES = {"sim_node": SIM, "policy_node": POLICY, "aedist_node": AEDIST,
         "recorder_node": RECORDER}


def validate(spec: ParamSpec, value: Any) -> Any:
    """Type-check (against the default's type) and check one value; ParamError if bad."""
    default = spec.default
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, list):
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
        value = list(value) if ok else value
    else:  # pragma: no cover
        ok = True
    if not ok:
        raise ParamError(f"parameter {spec.name!r}: expected {type(default).__name__} like "
                         f"{default!r}, got {value!r}")
    if spec.check is not None:
        err = spec.check(value)
        if err:
            raise ParamError(f"parameter {spec.name!r}={value!r} {err}")
    return value


def declare(node, specs) -> None:
    """Declare ``specs`` on an rclpy node (defaults + descriptions) with on-set validation."""
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

    by_name = {s.name: s for s in specs}
    for s in specs:
        node.declare_parameter(s.name, s.default, ParameterDescriptor(description=s.description))

    def on_set(params):
        for p in params:
            if p.name in by_name:
                try:
                    validate(by_name[p.name], p.value)
                except ParamError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def read(node, specs) -> dict[str, Any]:
    """Read and validate every declared parameter; ParamError on the first bad one."""
    out = {}
    for s in specs:
        value = node.get_parameter(s.name).value
        if isinstance(s.default, list) and value is None:
            value = []
        out[s.name] = validate(s, value)
    return out


def load_node_params(path: Optional[str], node: str) -> dict[str, Any]:
    """Defaults of ``node`` overlaid with its section of a params YAML file, validated.

    Offline tools (``score_bag``) read the same file as the live graph through this, so both
    use the same settings. Sections ``<node>`` and ``/**`` are honoured (``<node>`` wins).
    """
    import yaml

    specs = {s.name: s for s in NODES[node]}
    values = {name: s.default for name, s in specs.items()}
    if path:
        from aedist_ros.resources import params_path
        path = params_path(path)
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        if not isinstance(doc, dict):
            raise ParamError(f"{path}: expected a mapping of node names, got "
                             f"{type(doc).__name__}")
        for section in ("/**", node):
            body = (doc.get(section) or {}).get("ros__parameters", {})
            for key, value in body.items():
                if key in specs:
                    values[key] = value
    return {name: validate(specs[name], v) for name, v in values.items()
            if not (name == "checkpoint" and v == "")}
