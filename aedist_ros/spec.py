"""The one config spine: a typed dataclass base every settings object of the project uses.

A :class:`Spec` is a ``@dataclass`` whose fields carry a type annotation, a default and a
docstring (the hyperparameter's documentation, where it is declared). The base gives every
config the same behaviour, so a new setting is one annotated line:

* **coercion from annotations**: ``int``, ``float`` (ranges and finiteness are
  :meth:`Spec.check`'s), ``bool``, ``str``, ``dict``, ``Optional[X]``, ``tuple[int, ...]``,
  ``list[float]`` and the like, and nested specs (a mapping becomes the nested dataclass);
  numpy scalars are accepted, a value of the wrong type
  raises the spec's type error naming the key, the type and the value;
* **unknown keys** are rejected naming the allowed keys and the nearest match;
* **dotted overrides** (``env_kwargs.horizon``, ``transfer.steps``, ``ant.overrides.x``):
  through nested specs and into mapping fields (:meth:`Spec.apply_overrides`);
* **presets** by name from ``params/<preset_dir>/<name>.yaml`` through
  :func:`aedist_ros.resources.params_path`, or a YAML path (``yaml.safe_load``);
* **round trips** to plain dicts, YAML and JSON (:meth:`Spec.to_dict`, :meth:`Spec.to_yaml`,
  :meth:`Spec.from_yaml`, :meth:`Spec.to_json`, :meth:`Spec.from_json`).

Subclasses set the class attributes ``error`` / ``type_error`` (exception classes), ``what``
(how messages name the config) and ``preset_dir``, and put range checks in :meth:`Spec.check`.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import os
import typing
from typing import Any, ClassVar, Mapping, Optional, Sequence, Union

import yaml

__all__ = ["Spec", "SpecError", "SpecTypeError", "parse_set_items", "nearest", "jsonable",
           "is_int", "is_number"]


class SpecError(ValueError):
    """An invalid configuration value, key or preset (the message says what is allowed)."""


class SpecTypeError(SpecError, TypeError):
    """A configuration value of the wrong type."""


def nearest(key: str, allowed: Sequence[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest allowed key, or ``''``."""
    close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def parse_set_items(items: Sequence[str], error: type = SpecError) -> dict[str, Any]:
    """``['fast_lr=0.05', 'hidden_sizes=[64, 64]']`` -> dict; values are parsed as YAML."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise error(f"override {item!r} must look like key=value")
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise error(f"override {item!r}: value is not valid YAML") from None
    return out


def is_int(v: Any) -> bool:
    """True for an integer (Python or numpy scalar), not a boolean."""
    return isinstance(v, int) and not isinstance(v, bool) or type(v).__module__ == "numpy" \
        and hasattr(v, "dtype") and v.dtype.kind in "iu" and getattr(v, "ndim", 1) == 0


def is_number(v: Any) -> bool:
    """True for an integer or a float (Python or numpy scalar), not a boolean."""
    return is_int(v) or isinstance(v, float) or type(v).__module__ == "numpy" \
        and hasattr(v, "dtype") and v.dtype.kind == "f" and getattr(v, "ndim", 1) == 0


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool) or type(v).__name__ == "bool_"


def _type_name(tp: Any) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Union:
        inner = [a for a in args if a is not type(None)]
        return f"{_type_name(inner[0])} or null"
    if origin in (list, tuple):
        plural = {int: "integers", float: "numbers", str: "strings", bool: "booleans"}
        return f"a list of {plural.get(args[0], _type_name(args[0])) if args else 'values'}"
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string",
            dict: "a mapping"}.get(tp, getattr(tp, "__name__", str(tp)))


@dataclasses.dataclass
class Spec:
    """Base of every typed config (see the module docstring)."""

    error: ClassVar[type] = SpecError
    type_error: ClassVar[type] = SpecTypeError
    what: ClassVar[str] = "config"
    preset_dir: ClassVar[str] = ""
    preset_kind: ClassVar[str] = ""
    #: False: scalar fields are left to :meth:`check` (which then checks type and range in one
    #: message, as the metric configs do); lists still become tuples for tuple fields
    strict_types: ClassVar[bool] = True

    def __post_init__(self) -> None:
        self.validate()

    # -- hooks ------------------------------------------------------------------------------
    def check(self, where: str = "") -> None:
        """Range and cross-field checks of a subclass (``where``: the dotted prefix, e.g.
        ``'transfer.'``); raise ``self.error``."""

    def validate(self, where: str = "") -> "Spec":
        """Coerce every field from its annotation, then :meth:`check`; returns ``self``."""
        hints = self.field_types()
        for f in dataclasses.fields(self):
            setattr(self, f.name, self._coerce(where + f.name, getattr(self, f.name),
                                               hints[f.name]))
        self.check(where)
        return self

    # -- schema -----------------------------------------------------------------------------
    @classmethod
    def field_types(cls) -> dict[str, Any]:
        """Field name -> resolved annotation."""
        cached = cls.__dict__.get("_spec_hints")
        if cached is None:
            cached = typing.get_type_hints(cls)
            cls._spec_hints = cached
        return cached

    @classmethod
    def field_names(cls) -> list[str]:
        """Every key, in declaration order."""
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def _spec_type(cls, tp: Any) -> Optional[type]:
        return tp if isinstance(tp, type) and issubclass(tp, Spec) else None

    @classmethod
    def _coerce(cls, name: str, v: Any, tp: Any) -> Any:
        """``v`` as the annotation ``tp`` says, or the type error naming ``name``."""
        bad = cls.type_error(f"{name} must be {_type_name(tp)}, got {v!r} "
                             f"({type(v).__name__})")
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if not cls.strict_types:
            return tuple(v) if (origin or tp) is tuple and isinstance(v, list) else v
        if origin is Union:
            if v is None and type(None) in args:
                return None
            inner = [a for a in args if a is not type(None)]
            if v is None:
                raise bad
            try:
                return cls._coerce(name, v, inner[0])
            except cls.type_error:
                raise bad from None
        sub = cls._spec_type(tp)
        if sub is not None:
            if isinstance(v, sub):
                return v.validate(name + ".")
            if v is None:
                v = {}
            return sub.from_dict(v, where=name + ".")
        if tp is Any:
            return v
        if tp is bool:
            if not _is_bool(v):
                raise bad
            return bool(v)
        if tp is int:
            if not is_int(v):
                raise bad
            return int(v)
        if tp is float:
            if not is_number(v):
                raise bad
            return float(v)   # finiteness and ranges: check()
        if tp is str:
            if not isinstance(v, str):
                raise bad
            return v
        if tp is dict or origin is dict:
            if v is None:
                return {}
            if not isinstance(v, Mapping) or any(not isinstance(k, str) for k in v):
                raise cls.type_error(f"{name} must be a mapping with string keys, got {v!r}")
            return dict(v)
        if tp in (list, tuple) or origin in (list, tuple):
            if not isinstance(v, (list, tuple)):
                raise bad
            elem = args[0] if args else Any
            items = [cls._coerce(f"{name} entry", x, elem) for x in v] if elem is not Any \
                else list(v)
            return tuple(items) if (origin or tp) is tuple else items
        raise cls.error(f"internal: no type rule for {name!r} ({tp!r})")  # pragma: no cover

    # -- building ---------------------------------------------------------------------------
    @classmethod
    def unknown_key_error(cls, keys: Sequence[str], where: str = "") -> Exception:
        """The error for keys that are no field: names them, the nearest match, the allowed."""
        allowed = cls.field_names()
        keys = sorted(map(str, keys))
        sec = f" in section {where[:-1]!r}" if where else ""
        head = f"key {keys[0]!r}{nearest(keys[0], allowed)}" if len(keys) == 1 \
            else f"keys {keys}"
        return cls.error(f"unknown {cls.what} {head}{sec}; allowed: {', '.join(allowed)}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "") -> "Spec":
        """Build and validate from a mapping; unknown keys raise ``cls.error``."""
        if not isinstance(d, Mapping):
            sec = f"{where[:-1]} " if where else f"a {cls.what} "
            raise cls.type_error(f"{sec}must be a mapping of settings, got "
                                 f"{type(d).__name__}")
        unknown = [k for k in d if k not in cls.field_names()]
        if unknown:
            raise cls.unknown_key_error(unknown, where)
        obj = cls.__new__(cls)
        hints = cls.field_types()
        for f in dataclasses.fields(cls):
            if f.name in d:
                value = d[f.name]
                if (cls._spec_type(hints[f.name]) and isinstance(value, Mapping)
                        and f.default_factory is not dataclasses.MISSING):
                    # a nested section given in part: the rest keeps this field's default
                    value = {**f.default_factory().to_dict(), **value}
            elif f.default_factory is not dataclasses.MISSING:
                value = f.default_factory()
            else:
                value = f.default
            object.__setattr__(obj, f.name, value)
        return obj.validate(where)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-friendly dict (tuples become lists, nested specs dicts)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def replace(self, **changes: Any) -> "Spec":
        """A validated copy with ``changes`` (dotted keys allowed, same checks as
        :meth:`from_dict`)."""
        return type(self).from_dict(self.apply_overrides(self.to_dict(), changes))

    @classmethod
    def apply_overrides(cls, base: Mapping[str, Any],
                        overrides: Optional[Mapping[str, Any]]) -> dict[str, Any]:
        """``base`` (a dict of this spec's keys) with ``overrides`` applied; a dotted key walks
        into nested specs and mapping fields. Unknown keys raise ``cls.error``."""
        out = json.loads(json.dumps(dict(base), default=_plain))
        hints = cls.field_types()
        for key, value in (overrides or {}).items():
            if not isinstance(key, str):
                raise cls.type_error(f"override keys must be strings, got {key!r}")
            parts = key.split(".")
            if not all(parts):
                raise cls.error(f"override key {key!r} is not a dotted name")
            cls._set(out, parts, value, hints, key)
        return out

    @classmethod
    def _set(cls, node: dict, parts: list, value: Any, hints: Mapping[str, Any],
             key: str) -> None:
        head, rest = parts[0], parts[1:]
        if head not in hints:
            raise cls.unknown_key_error([head])
        if not rest:
            node[head] = value
            return
        tp = hints[head]
        sub = cls._spec_type(tp)
        if sub is not None:
            child = node.get(head)
            if not isinstance(child, dict):
                child = node[head] = {} if child is None else _plain(child)
            sub._set(child, rest, value, sub.field_types(), key)
            return
        if not (tp is dict or typing.get_origin(tp) is dict):
            takes = [k for k, t in hints.items()
                     if t is dict or typing.get_origin(t) is dict or cls._spec_type(t)]
            raise cls.error(f"dotted override {key!r}: {head!r} takes no sub-keys; only "
                            f"{takes} take sub-keys")
        child = node.get(head)
        if not isinstance(child, dict):
            child = node[head] = {}
        for p in rest[:-1]:
            nxt = child.get(p)
            if not isinstance(nxt, dict):
                nxt = child[p] = {}
            child = nxt
        child[rest[-1]] = value

    # -- presets ----------------------------------------------------------------------------
    @classmethod
    def _preset_word(cls) -> str:
        return f"{cls.preset_kind} preset" if cls.preset_kind else "preset"

    @classmethod
    def available_presets(cls) -> list[str]:
        """Names of the presets in ``params/<preset_dir>``."""
        from aedist_ros.resources import data_path
        folder = data_path("params", cls.preset_dir)
        if not os.path.isdir(folder):
            return []
        return sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".yaml"))

    @classmethod
    def preset_path(cls, name_or_path: Union[str, os.PathLike]) -> str:
        """An existing YAML file for a preset name (``'smoke'``) or path."""
        from aedist_ros.resources import params_path
        s = str(name_or_path)
        if s.endswith((".yaml", ".yml")) or "/" in s or os.sep in s:
            if not os.path.isfile(s):
                raise FileNotFoundError(f"{cls._preset_word()} file {s!r} does not exist")
            return s
        try:
            return params_path(s, cls.preset_dir)
        except FileNotFoundError:
            raise cls.error(f"unknown {cls._preset_word()} {s!r}; "
                            f"available: {', '.join(cls.available_presets()) or '(none)'} "
                            "(or give a path to a YAML file)") from None

    @classmethod
    def read_yaml(cls, path: Union[str, os.PathLike]) -> dict[str, Any]:
        """The mapping a YAML file holds (``{}`` for an empty file); ``cls.error`` otherwise."""
        with open(path) as fh:
            text = fh.read()
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise cls.error(f"{cls._preset_word()} {str(path)!r} is not valid YAML: "
                            f"{exc}") from None
        if data is None:
            return {}
        if not isinstance(data, Mapping):
            raise cls.error(f"{cls._preset_word()} {str(path)!r} must be a mapping of "
                            f"{cls.what} keys, got {type(data).__name__}")
        return dict(data)

    @classmethod
    def load(cls, name_or_path: Union[str, os.PathLike],
             overrides: Optional[Mapping[str, Any]] = None) -> "Spec":
        """Load a preset, apply dotted ``overrides``, validate. ``preset`` (when a field)
        defaults to the file's stem."""
        path = cls.preset_path(name_or_path)
        data = cls.read_yaml(path)
        unknown = [k for k in data if k not in cls.field_names()]
        if unknown:
            allowed = cls.field_names()
            raise cls.error(f"{cls._preset_word()} {path!r} has unknown key(s) "
                            f"{sorted(map(str, unknown))}{nearest(unknown[0], allowed)}; "
                            f"allowed: {', '.join(allowed)}")
        if "preset" in cls.field_names():
            data.setdefault("preset", os.path.splitext(os.path.basename(path))[0])
        return cls.from_dict(cls.apply_overrides(data, overrides))

    # -- text round trips -------------------------------------------------------------------
    def to_yaml(self) -> str:
        """YAML text that :meth:`from_yaml` reads back to an equal spec."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str) -> "Spec":
        """Inverse of :meth:`to_yaml`."""
        data = yaml.safe_load(text)
        return cls.from_dict({} if data is None else data)

    def to_json(self, **kwargs: Any) -> str:
        """JSON text that :meth:`from_json` reads back to an equal spec."""
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_json(cls, text: str) -> "Spec":
        """Inverse of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))


def _plain(v: Any) -> Any:
    """Specs -> dicts, tuples -> lists, numpy scalars -> Python, recursively."""
    if isinstance(v, Spec):
        return v.to_dict()
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and type(v).__module__ == "numpy":
        return v.item()
    return v


def jsonable(v: Any) -> Any:
    """``v`` ready for strict JSON, recursively: specs and mappings -> dicts (string keys),
    tuples and arrays -> lists, numpy scalars -> Python, non-finite floats -> None."""
    import math
    if isinstance(v, Spec):
        return jsonable(v.to_dict())
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if type(v).__module__ == "numpy":
        v = v.tolist() if hasattr(v, "tolist") else v
        if isinstance(v, list):
            return jsonable(v)
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return v
