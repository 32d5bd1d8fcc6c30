"""Every node parameter: name, default, description, allowed range and validation, declared
once; and the one params-file loader (rcl's section matching rules).

Nodes call :func:`declare` in ``__init__`` (each parameter with its default, description,
range and ``read_only`` flag, plus on-set / post-set callbacks) and :func:`read` to get a
validated dict. Before ``rclpy.init`` every executable runs :func:`preflight` over its ROS
arguments, so a bad value, an unknown or typo'd name, an unparsable ``-p`` or params file
or a params file that configures none of the started nodes is one :class:`ParamError` line
(exit 2) before anything is published.

Run-time changes (``ros2 param set``): the parameters built with ``dynamic=True`` below
(:func:`dynamic_names` lists them: rates and periods, the real-time factor, lockstep
timeout and fallback, scoring thresholds) are validated and applied by the node; every other
parameter is ``read_only`` (rclpy rejects the change with a reason). Types follow ROS 2 with
one exception: an integer given for a double parameter (``-p action_timeout_s:=3``) is taken
as that double at start (at run time rclpy insists on the declared type, as ``ros2 param
set`` users know).

Params files (``--params-file``, ``score_bag --params``, ``bringup --params``) are read by
:func:`load_params_file` and matched as rcl does: a section applies to a node when its name
matches the node's fully qualified name, with ``/**`` for any number of namespace tokens,
``/*`` for one, and a bare ``node`` meaning ``/node``; sections are merged in order of first
appearance (over every file, then ``-p`` rules, which rcl files under ``/**``), later values
win. ``params/*.yaml`` use ``/**/<node>:`` sections so they follow a node into any namespace.
"""
from __future__ import annotations

import difflib
import json
import math
import os
import re
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Optional

from aedist_ros.ros.topics import check_task_id


class ParamError(ValueError):
    """An invalid parameter value (the message names the parameter and what is allowed)."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``check(value)`` returns an error text or None.

    ``lo``/``hi`` bound a number (inclusive, ``lo_open`` excludes ``lo``; they become the
    descriptor's FloatingPointRange / IntegerRange); ``dynamic`` parameters may change at run
    time (the node applies them), the others are read-only.
    """

    name: str
    default: Any
    description: str
    check: Optional[Callable[[Any], Optional[str]]] = None
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    dynamic: bool = False

    def allowed(self) -> str:
        """What values are allowed, in words (for messages and the descriptor)."""
        kind = _TYPE_WORDS[_kind(self.default)]
        if self.lo is None and self.hi is None:
            return kind
        lb = "(" if self.lo_open else "["
        return f"{kind} in {lb}{_num(self.lo)}, {_num(self.hi)}]"


_TYPE_WORDS = {"bool": "a bool (true/false)", "double": "a number", "integer": "an integer",
               "string": "a string", "string_array": "a list of strings"}


def _kind(default) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, float):
        return "double"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, str):
        return "string"
    return "string_array"


def _num(v) -> str:
    return "inf" if v is None else (f"{v:g}" if isinstance(v, float) else str(v))


def _one_of(*allowed):
    return lambda v: None if v in allowed else f"must be one of {', '.join(map(str, allowed))}"


def _positive(v):
    return None if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else \
        "must be a positive number"


def _non_negative(v):
    return None if isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 else \
        "must be a non-negative number"


def _below_one(v):
    return None if v < 1 else "must be below 1 (some source episodes must be trained on)"


def _task_ids(v):
    if not v:
        return "must list at least one task id"
    try:
        for t in v:
            check_task_id(t)
    except ValueError as exc:
        return str(exc)
    return None if len(set(v)) == len(v) else "task ids must be unique"


def _task_specs(v):
    from aedist_ros.graph_tasks import parse_task_spec
    if not v:
        return "must list at least one task spec"
    try:
        for spec in v:
            parse_task_spec(spec)
    except ValueError as exc:
        return str(exc)
    return None


def _no_duplicate_keys(pairs):
    keys = [k for k, _ in pairs]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"duplicate key(s) {dup}")
    return dict(pairs)


def parse_json_object(text: str) -> dict:
    """A JSON object string (``''`` is ``{}``); ValueError on bad JSON, a non-object or
    duplicate keys."""
    try:
        obj = json.loads(text or "{}", object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as exc:
        raise ValueError(f"must be a JSON object string ({exc})") from None
    except ValueError as exc:
        raise ValueError(f"must be a JSON object without {exc}") from None
    if not isinstance(obj, dict):
        raise ValueError(f"must be a JSON object string, got a JSON {type(obj).__name__}")
    return obj


def _convention(v):
    from aedist_ros.sim.conventions import CONVENTIONS
    return None if v == "" or v in CONVENTIONS else \
        f"must be '' (not checked) or one of {', '.join(CONVENTIONS)}"


def _json_object(v):
    try:
        parse_json_object(v)
    except ValueError as exc:
        return str(exc)
    return None


def _source(v):
    if v == "meta":
        return None
    try:
        check_task_id(v)
    except ValueError as exc:
        return f"must be 'meta' or a task id ({exc})"
    return None


def _existing_file_or_empty(v):
    return None if v == "" or os.path.isfile(v) else f"file not found: {v!r}"


#: the largest seed (numpy / torch take 32-bit seeds per derived stream)
MAX_SEED = 2**31 - 1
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
              "fallback action is used (and the timeout counter incremented)", _positive,
              lo=0.0, hi=3600.0, lo_open=True, dynamic=True),
    ParamSpec("fallback", "zero", "action used on timeout: zero or hold (the last action)",
              _one_of("zero", "hold"), dynamic=True),
    ParamSpec("step_threads", 1, "lockstep: 1 steps each task as its action arrives; more "
              "keep the actions until every awaiting task has one, then step those tasks "
              "together on this many threads (same runs per task)", _positive, lo=1, hi=64),
    ParamSpec("real_time_factor", 1.0, "free mode: simulated seconds per wall second "
              "(0 = as fast as possible)", _non_negative, lo=0.0, hi=1000.0, dynamic=True),
    ParamSpec("horizon", 200, "control steps per episode", _positive, lo=1, hi=1_000_000),
    ParamSpec("max_episodes", 0, "stop stepping after this many episodes per task (0 = never)",
              _non_negative, lo=0, hi=1_000_000_000),
    ParamSpec("seed", 0, "seed of task i's environment is seed + 1000 * i + episode",
              _non_negative, lo=0, hi=MAX_SEED),
    ParamSpec("env_kwargs", "{}", "JSON object of extra environment constructor arguments",
              _json_object),
    ParamSpec("start_paused", False, "start paused (pause / unpause at run time with the "
              "pause service)"),
    ParamSpec("min_subscribers", 0, "lockstep: start once /aedist/observation has a subscriber "
              "(the policy) and /aedist/transition has this many (aedist_node, recorder)",
              _non_negative, lo=0, hi=1000),
    ParamSpec("min_action_publishers", 0, "lockstep: start once /aedist/action has this many "
              "matched publishers (the policy's writer: its first actions are not lost to "
              "discovery)", _non_negative, lo=0, hi=1000),
    ParamSpec("start_delay_s", 0.0, "lockstep: extra seconds to wait once subscribers are "
              "there (lets a recorder finish subscribing to every topic)", _non_negative,
              lo=0.0, hi=3600.0),
)

POLICY = (
    ParamSpec("checkpoint", "", "meta-policy checkpoint from train_maml (required)",
              lambda v: "is required" if not v else _existing_file_or_empty(v)),
    ParamSpec("adapt_after_episodes", 2, "take the inner-loop step(s) for a task after this "
              "many of its episodes (0 = only when the adapt service is called)", _non_negative,
              lo=0, hi=1_000_000),
    ParamSpec("adapt_steps", 1, "inner-loop gradient steps per adaptation", _positive,
              lo=1, hi=100),
    ParamSpec("adapt_step_size", 0.1, "inner-loop step size alpha (first step; later steps "
              "use half of it, as in the MAML evaluation protocol)", _positive,
              lo=0.0, hi=100.0, lo_open=True),
    ParamSpec("deterministic", False, "serve the mean action instead of sampling"),
    ParamSpec("seed", 0, "seed of the action noise (per task: seed + task index)",
              _non_negative, lo=0, hi=MAX_SEED),
    ParamSpec("convention", "", "Ant convention of the sim served (project or rllab; '' = not "
              "checked): a checkpoint trained under the other is refused", _convention),
)

AEDIST = (
    ParamSpec("metric", "ae", "transfer metric: ae, vae, recurrent or rbm",
              _one_of("ae", "vae", "recurrent", "rbm"), dynamic=True),
    ParamSpec("metric_config", "{}", "JSON object of metric hyperparameters (see "
              "aedist_ros.metric)", _json_object, dynamic=True),
    ParamSpec("source", "meta", "training data: a task id, or 'meta' for the meta-policy's "
              "(unadapted) rollouts over every task", _source, dynamic=True),
    ParamSpec("min_source_samples", 500, "train once the source has this many tuples",
              _positive, lo=1, hi=10_000_000, dynamic=True),
    ParamSpec("min_target_samples", 64, "targets with fewer tuples report insufficient data",
              _positive, lo=1, hi=10_000_000, dynamic=True),
    ParamSpec("max_samples_per_task", 20000, "keep at most this many recent tuples per task",
              _positive, lo=1, hi=10_000_000),
    ParamSpec("score_period_s", 5.0, "seconds between retrain-and-score rounds", _positive,
              lo=0.0, hi=86400.0, lo_open=True, dynamic=True),
    ParamSpec("holdout_fraction", 0.25, "fraction of the source's most recent episodes held "
              "out of training; the source's own score uses only them", _below_one,
              lo=0.0, hi=1.0, dynamic=True),
    ParamSpec("score_on_timer", True, "retrain and score every score_period_s (else only on "
              "the score_now service)", dynamic=True),
    ParamSpec("seed", 0, "seed of the metric's initialisation and training", _non_negative,
              lo=0, hi=MAX_SEED, dynamic=True),
    ParamSpec("score_unannounced", False, "also score transitions of task ids that no sim "
              "announced on /aedist/sim/tasks (else they are held, counted and not scored)"),
    ParamSpec("expect_received", 0, "score_now waits until this many transitions were "
              "received, then scores exactly those (0 = score what has arrived); settable "
              "at run time", _non_negative, lo=0, hi=1_000_000_000, dynamic=True),
    ParamSpec("score_now_timeout_s", 60.0, "longest wait of score_now for expect_received "
              "(the reply then has success false and the counts so far)", _positive,
              lo=0.0, hi=86400.0, lo_open=True, dynamic=True),
)

RECORDER = (
    ParamSpec("output", "", "bag directory to create (empty: rosbag2_<date-time> here)"),
    ParamSpec("topics", [""], "topics to record; [''] or empty = every discovered topic"),
    ParamSpec("exclude", ["/rosout", "/parameter_events"], "topics never recorded"),
    ParamSpec("discovery_period_s", 0.5, "seconds between topic discovery passes", _positive,
              lo=0.0, hi=3600.0, lo_open=True, dynamic=True),
    ParamSpec("max_bag_size", 0, "split the bag after this many bytes (0 = never)",
              _non_negative, lo=0, hi=2**62),
)

#: parameters rclpy declares on every node itself (validated, never declared by us)
BUILTIN = (
    ParamSpec("use_sim_time", False, "take time from /clock (declared by rclpy)"),
    ParamSpec("start_type_description_service", True, "type description service (rclpy)"),
)

NODES = {"sim_node": SIM, "policy_node": POLICY, "aedist_node": AEDIST,
         "recorder_node": RECORDER}


def dynamic_names(node: str) -> list:
    """The parameters of ``node`` that may change at run time (applied by the node)."""
    return [s.name for s in NODES[node] if s.dynamic]


def validate(spec: ParamSpec, value: Any) -> Any:
    """Type-check (against the default's type; an int is accepted for a double), range-check
    and check one value; returns it (as the declared type); ParamError if bad."""
    kind = _kind(spec.default)
    if kind == "bool":
        ok = isinstance(value, bool)
    elif kind == "double":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "string":
        ok = isinstance(value, str)
    else:
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
        value = list(value) if ok else value
    if not ok:
        raise ParamError(f"parameter {spec.name!r}={value!r}: expected "
                         f"{_TYPE_WORDS[kind]} like {spec.default!r}, got "
                         f"{_type_word(value)}")
    if kind in ("double", "integer"):
        bad = not math.isfinite(value) or (spec.lo is not None and (
            value <= spec.lo if spec.lo_open else value < spec.lo)) or (
            spec.hi is not None and value > spec.hi)
        if bad:
            raise ParamError(f"parameter {spec.name!r}={value!r} is out of range: allowed "
                             f"{spec.allowed()}")
    if spec.check is not None:
        err = spec.check(value)
        if err:
            raise ParamError(f"parameter {spec.name!r}={value!r} {err}")
    return value


def _type_word(value) -> str:
    if isinstance(value, dict):
        return "a mapping (quote JSON object strings: name:='{\"key\": 1}')"
    if isinstance(value, (list, tuple)):
        return "a list" if all(isinstance(v, str) for v in value) else \
            "a list that is not all strings"
    if isinstance(value, (bool, int, float, str)):
        return _TYPE_WORDS[_kind(value)].split(" (")[0]
    return type(value).__name__


def env_kwargs_error(family: str, kwargs: dict) -> Optional[str]:
    """Why ``kwargs`` cannot go to ``family``'s env constructor (unknown keys), or None."""
    import inspect

    from aedist_ros.sim import env_class
    names: set = set()
    for klass in env_class(family).__mro__:   # a subclass passing **kwargs on: its bases too
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(vars(klass)["__init__"]).parameters
        names.update(k for k, p in params.items()
                     if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
        if not any(p.kind == p.VAR_KEYWORD for p in params.values()):
            break
    else:
        return None
    allowed = sorted(k for k in names if k not in ("self", "family", "task", "horizon"))
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        return f"has key(s) {unknown} that {family} envs do not take; allowed: {allowed}"
    return None


def check_config(node: str, cfg: dict) -> None:
    """Checks across parameters of one node's validated config (ParamError if bad)."""
    if node == "sim_node":
        ids, specs = cfg["task_ids"], cfg["task_specs"]
        if len(ids) != len(specs):
            raise ParamError(f"task_ids has {len(ids)} entries but task_specs has "
                             f"{len(specs)}; they must pair up one to one")
        from aedist_ros.graph_tasks import parse_task_spec
        kwargs = parse_json_object(cfg["env_kwargs"])
        for family in sorted({parse_task_spec(s).family for s in specs}):
            err = env_kwargs_error(family, kwargs)
            if err:
                raise ParamError(f"parameter 'env_kwargs'={cfg['env_kwargs']!r} {err}")
    elif node == "aedist_node":
        from aedist_ros.metric import make_metric
        mconf = parse_json_object(cfg["metric_config"])
        mconf.setdefault("min_samples", cfg["min_target_samples"])
        mconf.setdefault("seed", cfg["seed"])
        try:
            make_metric(cfg["metric"], **mconf)
        except (TypeError, ValueError) as exc:
            raise ParamError(f"parameter 'metric_config'={cfg['metric_config']!r} is not a "
                             f"valid {cfg['metric']!r} config: {exc}") from None


def descriptor(spec: ParamSpec):
    """The rcl_interfaces ParameterDescriptor of ``spec`` (range, read_only, constraints)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(description=spec.description, read_only=not spec.dynamic,
                            additional_constraints=f"allowed: {spec.allowed()}"
                            + ("" if spec.dynamic else "; read-only at run time"))
    kind = _kind(spec.default)
    if kind == "double" and (spec.lo is not None or spec.hi is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.lo if spec.lo is not None else -math.inf),
            to_value=float(spec.hi if spec.hi is not None else math.inf), step=0.0)]
    elif kind == "integer" and (spec.lo is not None or spec.hi is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.lo if spec.lo is not None else -2**63),
            to_value=int(spec.hi if spec.hi is not None else 2**63 - 1), step=1)]
    return d


def declare(node, specs, apply: Optional[Callable[[dict], None]] = None) -> None:
    """Declare ``specs`` on an rclpy node (defaults, descriptors with ranges and read_only)
    and install run-time callbacks: the on-set callback validates a change of a dynamic
    parameter (type, range, check, cross checks with the node's other values) and rejects it
    with the reason; the post-set callback hands the accepted values to ``apply(dict)``.
    Without ``apply`` every parameter is read-only. An integer override of a double
    parameter is taken as that double (see the module docstring)."""
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.parameter import Parameter

    overrides = getattr(node, "_parameter_overrides", None)
    for s in specs:
        given = (overrides or {}).get(s.name)
        if given is not None and _kind(s.default) == "double" \
                and given.type_ == Parameter.Type.INTEGER:
            overrides[s.name] = Parameter(s.name, value=float(given.value))
        d = descriptor(s)
        if apply is None:
            d.read_only = True
        node.declare_parameter(s.name, s.default, d)
    by_name = {s.name: s for s in specs}
    node_name = next((n for n, sp in NODES.items() if sp is specs), None)

    def on_set(params):
        changed = {}
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            if apply is None or not spec.dynamic:
                return SetParametersResult(successful=False, reason=(
                    f"parameter {p.name!r} is read-only at run time; restart the node "
                    f"(dynamic: {', '.join(n for n in by_name if by_name[n].dynamic)})"))
            try:
                changed[p.name] = validate(spec, p.value)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if changed and node_name is not None:
            cfg = {s.name: node.get_parameter(s.name).value for s in specs}
            cfg.update(changed)
            try:
                check_config(node_name, cfg)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def post_set(params):
        changed = {p.name: validate(by_name[p.name], p.value) for p in params
                   if p.name in by_name}
        if changed and apply is not None:
            apply(changed)

    node.add_on_set_parameters_callback(on_set)
    if apply is not None:
        node.add_post_set_parameters_callback(post_set)


def read(node, specs) -> dict[str, Any]:
    """Read and validate every declared parameter; ParamError on the first bad one."""
    out = {}
    for s in specs:
        value = node.get_parameter(s.name).value
        if isinstance(s.default, list) and value is None:
            value = []
        out[s.name] = validate(s, value)
    node_name = next((n for n, sp in NODES.items() if sp is specs), None)
    if node_name is not None:
        check_config(node_name, out)
    return out


# ------------------------------------------------------------------------- params files
def _rcl_loader():
    """A SafeLoader typing plain scalars as rcl does where PyYAML differs (``1e3`` is a
    double, as strtod reads it)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))
    return Loader


def parse_value(text: str, what: str) -> Any:
    """One ``-p name:=value`` value, typed as rcl types it (ParamError if unparsable)."""
    import yaml
    try:
        return yaml.load(text, Loader=_rcl_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ParamError(f"{what}: value {text!r} does not parse as YAML "
                         f"({' '.join(str(exc).split())})") from None


def load_params_file(path: str) -> list:
    """The sections of a ROS 2 params file, in file order: ``[(section, {name: value})]``
    with nested mappings flattened to dotted names. ParamError (naming the file and what is
    wrong) on unreadable text, YAML errors, or a layout other than
    ``<section>: {ros__parameters: {...}}``."""
    import yaml

    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamError(f"params file {path!r} is unreadable: {exc}") from None
    try:
        doc = yaml.load(text, Loader=_rcl_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ParamError(f"params file {path!r} is not valid YAML: "
                         f"{' '.join(str(exc).split())}") from None
    if doc is None:
        return []
    if not isinstance(doc, dict):
        raise ParamError(f"params file {path!r}: expected a mapping of node names to "
                         f"{{ros__parameters: ...}}, got a {type(doc).__name__}")
    sections = []
    for name, body in doc.items():
        if not isinstance(name, str):
            raise ParamError(f"params file {path!r}: section name {name!r} is not a string")
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParamError(f"params file {path!r}: section {name!r} must be a mapping with "
                             f"a 'ros__parameters' mapping, got {body!r:.60}")
        extra = sorted(set(body) - {"ros__parameters"})
        if extra:
            raise ParamError(f"params file {path!r}: section {name!r} has key(s) {extra} "
                             "beside 'ros__parameters'")
        params = body["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParamError(f"params file {path!r}: {name}.ros__parameters must be a "
                             f"mapping, got {params!r:.60}")
        sections.append((_section_name(name), _flatten(params)))
    return sections


def _flatten(params: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _section_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def section_matches(section: str, fqn: str) -> bool:
    """rcl's rule: does params-file section ``section`` apply to the node ``fqn``
    (``/**`` any number of tokens, ``/*`` exactly one, a bare name is ``/name``)?"""
    rx = re.escape(_section_name(section)).replace(r"/\*\*", r"(?:/[^/]+)*")
    rx = rx.replace(r"/\*", r"/[^/]+")
    return re.fullmatch(rx, fqn) is not None


def fqn(name: str, namespace: str = "/") -> str:
    """The fully qualified name of node ``name`` in ``namespace``."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


@dataclass
class RosArgs:
    """What :func:`parse_ros_args` found in a command line's ``--ros-args`` blocks."""

    sources: list          # [(origin, section, {name: value})], in rcl's order
    files: list            # params files given
    namespace: str = "/"
    node_name: Optional[str] = None


def split_ros_args(argv: Iterable[str]) -> tuple:
    """Split a command line into (own arguments, ROS arguments starting at
    ``--ros-args``); a lone ``--`` before ``--ros-args`` (or at the end) is dropped."""
    argv = list(argv)
    i = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    own, ros = argv[:i], argv[i:]
    if own and own[-1] == "--":
        own = own[:-1]
    return own, ros


def parse_ros_args(argv: Iterable[str]) -> RosArgs:
    """Params files, ``-p`` rules and the ``__ns`` / ``__node`` remaps of ``argv``'s
    ``--ros-args`` blocks (ParamError on an unparsable rule, a missing or bad file)."""
    argv = list(argv)
    out = RosArgs([], [])
    i, inside = 0, False
    with_value = {"--log-level", "--log-config-file", "-e", "--enclave", "--log-file-name"}
    while i < len(argv):
        tok = argv[i]
        if tok == "--ros-args":
            inside = True
        elif tok == "--":
            inside = False
        elif inside and tok in ("-p", "--param", "--params-file", "-r", "--remap"):
            if i + 1 >= len(argv):
                raise ParamError(f"ROS argument {tok} needs a value")
            val = argv[i + 1]
            i += 1
            if tok == "--params-file":
                out.files.append(val)
                for section, body in load_params_file(val):
                    out.sources.append((val, section, body))
            elif tok in ("-p", "--param"):
                name, sep, text = val.partition(":=")
                if not sep or not name:
                    raise ParamError(f"ROS argument '-p {val}' is not of the form "
                                     "name:=value")
                if ":" in name:
                    raise ParamError(f"ROS argument '-p {val}': node-prefixed parameter rules "
                                     "(node:name:=value) are not applied by rclpy; use "
                                     "name:=value or a params file section")
                out.sources.append(("-p", "/**", {name: parse_value(text, f"-p {name}")}))
            else:
                lhs, sep, rhs = val.partition(":=")
                if lhs in ("__ns", "__node"):
                    if lhs == "__ns":
                        out.namespace = rhs
                    else:
                        out.node_name = rhs
        elif inside and tok in with_value:
            i += 1
        i += 1
    return out


def _suggest(name: str, names: Iterable[str]) -> str:
    near = difflib.get_close_matches(name, sorted(names), n=1, cutoff=0.6)
    return f"; did you mean {near[0]!r}?" if near else ""


def resolve(sources: list, node_fqn: str) -> tuple[dict, list]:
    """The overrides rcl gives node ``node_fqn`` from ``sources`` (see the module docstring):
    ``({name: (value, origin)}, [matched section names])``."""
    merged: "OrderedDict[str, dict]" = OrderedDict()
    for origin, section, body in sources:
        slot = merged.setdefault(section, {})
        for k, v in body.items():
            slot[k] = (v, origin)
    values, matched = {}, []
    for section, body in merged.items():
        if section_matches(section, node_fqn):
            matched.append(section)
            values.update(body)
    return values, matched


def preflight(argv: Iterable[str], nodes: Iterable[str],
              overrides: Optional[dict] = None) -> tuple[dict, list]:
    """Validate what ``argv``'s ROS arguments give each of ``nodes`` (node names, started in
    one process) before ``rclpy.init``: unknown or typo'd names, values, cross checks.

    ``overrides`` (``{node: {name: value}}``) are values the program itself passes (they win,
    as ``parameter_overrides`` do). Returns ``({node: validated config}, [warnings])``;
    ParamError on the first problem.
    """
    args = parse_ros_args(argv)
    nodes = list(nodes)
    if args.node_name and len(nodes) == 1:
        started = {nodes[0]: fqn(args.node_name, args.namespace)}
    else:
        started = {n: fqn(n, args.namespace) for n in nodes}
    builtin = {s.name: s for s in BUILTIN}
    every = set(builtin).union(*({s.name for s in NODES[n]} for n in nodes))
    warnings = []
    # every file must configure a started node; sections naming no node get a warning
    for path in args.files:
        sections = [s for o, s, _ in args.sources if o == path]
        hits = [s for s in sections if any(section_matches(s, f) for f in started.values())]
        if sections and not hits:
            raise ParamError(f"params file {path!r}: none of its sections {sections} applies "
                             f"to {', '.join(sorted(started.values()))}")
        for s in sections:
            last = s.rsplit("/", 1)[-1]
            if last not in ("**", "*") and last not in NODES and s not in hits:
                warnings.append(f"params file {path!r}: section {s!r} matches no node of this "
                                f"graph{_suggest(last, NODES)}")
    configs = {}
    for node, node_fqn in started.items():
        specs = {s.name: s for s in NODES[node]}
        values, _ = resolve(args.sources, node_fqn)
        known = set(specs) | set(builtin)
        for origin, section, body in args.sources:   # a section naming this node: its keys
            if section.rsplit("/", 1)[-1] not in ("*", "**") \
                    and section_matches(section, node_fqn):
                for name in sorted(set(body) - known):
                    raise ParamError(f"params file {origin!r}, section {section!r}: {node} "
                                     f"has no parameter {name!r}{_suggest(name, known)} "
                                     f"(parameters: {', '.join(sorted(specs))})")
        for name, (value, origin) in values.items():
            where = "-p" if origin == "-p" else f"params file {origin!r}"
            if name not in known:
                if origin == "-p" and len(nodes) == 1 or name not in every:
                    pool = known if len(nodes) == 1 else every
                    raise ParamError(f"{where}: {node} has no parameter {name!r}"
                                     f"{_suggest(name, pool)} (parameters: "
                                     f"{', '.join(sorted(specs))})")
                continue
            spec = specs.get(name) or builtin[name]
            validate(spec, value)
        cfg = {name: s.default for name, s in specs.items()}
        cfg.update({k: v for k, (v, _) in values.items() if k in specs})
        cfg.update((overrides or {}).get(node, {}))
        cfg = {name: validate(specs[name], v) for name, v in cfg.items()}
        check_config(node, cfg)
        configs[node] = cfg
    return configs, warnings


def file_sources(path: str) -> list:
    """:func:`parse_ros_args`-style sources of one params file."""
    return [(path, section, body) for section, body in load_params_file(path)]


def load_node_params(path: Optional[str], node: str, namespace: str = "/") -> dict[str, Any]:
    """Defaults of ``node`` overlaid with what a params YAML file gives it under rcl's
    matching rules (:func:`resolve`), validated.

    Offline tools (``score_bag``) read the same file as the live graph through this, so both
    use the same settings. ParamError on a bad file, an unknown name in a section for this
    node, or a bad value.
    """
    argv = []
    if path:
        from aedist_ros.resources import params_path
        try:
            argv = ["--ros-args", "--params-file", params_path(path)]
        except FileNotFoundError as exc:
            raise ParamError(str(exc)) from None
    if namespace not in ("", "/"):
        argv += ["--ros-args", "-r", f"__ns:={namespace}"]
    configs, _ = preflight(argv, [node], {})
    cfg = configs[node]
    return {k: v for k, v in cfg.items() if not (k == "checkpoint" and v == "")}
