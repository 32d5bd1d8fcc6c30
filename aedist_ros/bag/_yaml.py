"""YAML text of ``metadata.yaml`` and of QoS profile lists: PyYAML's safe emitter.

rosbag2 reads these with yaml-cpp, which takes any YAML block or flow document; its own
``YAML::Dump`` style (sequences indented under their key) is a matter of looks, not of
meaning, so the text is ``yaml.safe_dump`` with insertion order kept. One addition: a string
is written plain only when it starts with a letter, ``_`` or ``/`` and holds only safe
characters; anything else (``1e3``, ``0x1F``, ``2024-01-01``...) is double-quoted, because
PyYAML resolves plain scalars by YAML 1.1 rules while yaml-cpp, ruamel.yaml and JavaScript
readers use YAML 1.2's, and the two disagree on such numbers. The tests read every written
file back with PyYAML, ruamel.yaml, rosbags and mcap_ros2.
"""

from __future__ import annotations

import re

import yaml

__all__ = ["dump_yaml"]

_PLAIN_RE = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.+\- ]*$")


class _Dumper(yaml.SafeDumper):
    """SafeDumper that double-quotes every string not safely plain in YAML 1.1 and 1.2."""


def _represent_str(dumper: yaml.SafeDumper, value: str):
    style = None if _PLAIN_RE.match(value) else '"'
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _represent_str)


def dump_yaml(value: dict | list) -> str:
    """Block-style safe YAML of a dict or list, keys in insertion order, Unicode kept."""
    if not isinstance(value, (dict, list)):
        raise TypeError(f"dump_yaml needs a dict or list, got {type(value).__name__}")
    return yaml.dump(value, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16)
