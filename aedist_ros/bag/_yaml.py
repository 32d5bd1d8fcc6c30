"""A small YAML emitter in yaml-cpp's block style (what rosbag2's ``YAML::Dump`` writes).

Mappings keep insertion order; a block sequence under a mapping key is indented by two
spaces (the ``- item`` lines sit two columns right of ``key:``), unlike PyYAML's default.
Only dicts, lists, str, int, bool and ``None`` are supported: enough for ``metadata.yaml``
and QoS profiles. Keys and strings are plain when that reads back unchanged, else quoted.
"""

from __future__ import annotations

import json
import re
from typing import Any

import yaml

__all__ = ["dump_yaml"]

# Plain (unquoted) scalars: start with a letter, '/' or '_' (so nothing that YAML 1.1 or 1.2
# could read as a number), then only safe characters. Anything else is double-quoted.
_PLAIN_RE = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.+\- ]*$")


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        if value and _PLAIN_RE.match(value) and value == value.strip():
            try:
                if yaml.safe_load(value) == value:
                    return value
            except yaml.YAMLError:
                pass
        return json.dumps(value)  # a JSON string is a valid YAML double-quoted scalar
    raise TypeError(f"cannot emit {type(value).__name__} in metadata YAML; "
                    "allowed: dict, list, str, int, bool, None")


def _is_block(value: Any) -> bool:
    return isinstance(value, (dict, list)) and bool(value)


def _inline(value: Any) -> str:
    if isinstance(value, list):
        return "[]"
    if isinstance(value, dict):
        return "{}"
    return _scalar(value)


def _emit_mapping(mapping: dict, indent: int) -> list[str]:
    lines: list[str] = []
    pad = " " * indent
    for key, value in mapping.items():
        if not isinstance(key, str):
            raise TypeError(f"metadata YAML keys must be str, got {type(key).__name__}")
        key = _scalar(key)
        if isinstance(value, dict) and value:
            lines.append(f"{pad}{key}:")
            lines.extend(_emit_mapping(value, indent + 2))
        elif isinstance(value, list) and value:
            lines.append(f"{pad}{key}:")
            lines.extend(_emit_sequence(value, indent + 2))
        else:
            lines.append(f"{pad}{key}: {_inline(value)}")
    return lines


def _emit_sequence(items: list, indent: int) -> list[str]:
    lines: list[str] = []
    pad = " " * indent
    for item in items:
        if _is_block(item):
            inner = indent + 2
            sub = (_emit_mapping(item, inner) if isinstance(item, dict)
                   else _emit_sequence(item, inner))
            sub[0] = f"{pad}- {sub[0][inner:]}"
            lines.extend(sub)
        else:
            lines.append(f"{pad}- {_inline(item)}")
    return lines


def dump_yaml(value: dict | list) -> str:
    """Dump a tree of dicts/lists/scalars in yaml-cpp's block style (sequences indented).

    Keys keep their insertion order; strings are plain when that reads back as the same
    string, otherwise double-quoted; empty lists/dicts are ``[]``/``{}``, ``None`` is ``~``.
    The result ends with a newline.
    """
    if isinstance(value, dict):
        lines = _emit_mapping(value, 0)
    elif isinstance(value, list):
        lines = _emit_sequence(value, 0) if value else ["[]"]
    else:
        raise TypeError(f"dump_yaml needs a dict or list, got {type(value).__name__}")
    return "\n".join(lines) + "\n"
