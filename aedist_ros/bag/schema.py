"""Message definitions (``ros2msg`` schema text) and type hashes, found without ROS.

rosbag2's MCAP storage plugin stores, for every message type, a schema with encoding
``ros2msg`` whose text is built like this (``LocalMessageDefinitionSource`` /
``message_definition_cache.cpp`` in ``rosbag2_storage_mcap``):

* the type's ``.msg`` file, verbatim;
* then, for each dependency, depth first, in sorted order, each at most once::

      "\\n" + "=" * 80 + "\\n" + "MSG: <name>\\n" + <that type's full text>

  where ``<name>`` is the type as written in the field declaration (``std_msgs/Header``,
  ``builtin_interfaces/Time``); a type of the same package written without a package
  (``MultiArrayLayout``) becomes ``<package>/<Type>``.

Interface files are looked up the way ``ament_index`` does it: ``<prefix>/share/<pkg>/msg/
<Type>.msg`` for each prefix in ``AMENT_PREFIX_PATH`` (colon separated, searched first),
then ``sys.prefix`` (a venv holding the pip-installed ROS 2 wheels is an ament prefix).

Nothing here imports rclpy.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

from .errors import MessageDefinitionNotFoundError, MessageDefinitionSyntaxError

__all__ = [
    "PRIMITIVE_TYPES",
    "ament_prefixes",
    "normalize_type_name",
    "find_interface_file",
    "parse_msg",
    "msg_dependencies",
    "msg_definition",
    "type_hash",
]

#: Built-in field types of the ROS 2 ``.msg`` language (Jazzy). ``time`` and ``duration``
#: (ROS 1) are not among them: in Jazzy they are ``builtin_interfaces/Time`` and ``/Duration``.
#: ``wstring`` is a primitive here; rosbag2's dependency regex does not list it (a ``.msg``
#: with a ``wstring`` field makes rosbag2 fall back to ``ros2idl``), see ``msg_dependencies``.
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

#: The separator line rosbag2 puts between concatenated definitions (80 ``=``).
DEFINITION_SEPARATOR = "=" * 80

_TYPE_NAME_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")


def ament_prefixes() -> tuple[Path, ...]:
    """Install prefixes searched for interface files, in search order.

    The entries of ``AMENT_PREFIX_PATH`` (colon separated, empty entries ignored) come
    first, then ``sys.prefix``; duplicates are dropped.
    """
    raw = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    raw.append(sys.prefix)
    seen: list[Path] = []
    for entry in raw:
        path = Path(entry)
        if path not in seen:
            seen.append(path)
    return tuple(seen)


def normalize_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(package, 'msg', Type)``.

    Raises:
        TypeError: ``type_name`` is not a string.
        ValueError: it is not of the form ``pkg/msg/Type`` or ``pkg/Type``.
    """
    if not isinstance(type_name, str):
        raise TypeError(f"message type name must be a str such as 'std_msgs/msg/Float64', "
                        f"got {type(type_name).__name__}")
    match = _TYPE_NAME_RE.match(type_name)
    if match is None:
        raise ValueError(f"message type name {type_name!r} is not understood: expected "
                         "'<package>/msg/<Type>' or '<package>/<Type>' (letters, digits, '_')")
    return match.group(1), "msg", match.group(3)


def find_interface_file(type_name: str, extension: str,
                        prefixes: tuple[Path, ...] | None = None
                        ) -> tuple[Path | None, list[Path]]:
    """Locate ``<prefix>/share/<pkg>/msg/<Type><extension>`` in the first prefix that has it.

    Returns:
        ``(path or None, candidate paths looked at, in order)``.
    """
    package, namespace, name = normalize_type_name(type_name)
    looked: list[Path] = []
    for prefix in prefixes if prefixes is not None else ament_prefixes():
        candidate = prefix / "share" / package / namespace / f"{name}{extension}"
        looked.append(candidate)
        if candidate.is_file():
            return candidate, looked
    return None, looked


# rosbag2_storage_mcap's message_definition_cache.cpp finds dependencies with this regex over
# the .msg text (not with a parser), keeping each type name as written.
_ROSBAG2_FIELD_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def parse_msg(text: str, package: str = "pkg", name: str = "Msg"):
    """Parse and validate the text of a ``.msg`` file with ROS 2's own parser.

    Returns ``rosidl_adapter.parser.MessageSpecification`` (``.fields``, ``.constants``): the
    parser the ROS 2 build (rosidl) uses, installed with the ROS wheels. ``package`` resolves
    bare type names (``Header`` is ``std_msgs/Header`` there).

    Raises:
        MessageDefinitionSyntaxError: the text is not a valid ``.msg`` definition (the message
            is rosidl's, naming the offending field or value).
    """
    import contextlib
    import io

    from rosidl_adapter.parser import InvalidSpecification, InvalidValue, parse_message_string

    try:
        # rosidl also prints each error to stderr before raising it: keep one message
        with contextlib.redirect_stderr(io.StringIO()):
            return parse_message_string(package, name, text)
    except (InvalidSpecification, InvalidValue, NameError, ValueError, TypeError,
            IndexError) as exc:
        raise MessageDefinitionSyntaxError(f"{package}/msg/{name}: {exc}") from None


def msg_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, sorted, each once, as rosbag2 names them.

    The text is validated by rosidl's parser (:func:`parse_msg`); the names follow rosbag2's
    own rule, a regex over the text (``_ROSBAG2_FIELD_RE``): a type written with a package
    (``std_msgs/Header``, ``std_msgs/msg/Header``) is kept as written; a bare type
    (``MultiArrayLayout``) becomes ``<package>/MultiArrayLayout``. The order is plain byte
    order, as in rosbag2's ``std::set<std::string>``.
    """
    parse_msg(text, package)
    deps: set[str] = set()
    for match in _ROSBAG2_FIELD_RE.finditer(text):
        name = match.group(1)
        if name not in PRIMITIVE_TYPES:  # wstring too: see PRIMITIVE_TYPES
            deps.add(name if "/" in name else f"{package}/{name}")
    return sorted(deps)


def _read_text(path: Path) -> str:
    # newline="" keeps the file's bytes (CRLF included) exactly as rosbag2's ifstream does.
    with open(path, encoding="utf-8", newline="") as handle:
        return handle.read()


def _load_msg(type_name: str, prefixes: tuple[Path, ...], root: str) -> tuple[str, list[str]]:
    path, looked = find_interface_file(type_name, ".msg", prefixes)
    if path is None:
        where = "\n  ".join(str(p) for p in looked)
        needed = "" if type_name == root else f" (needed by {root!r})"
        raise MessageDefinitionNotFoundError(
            f"no .msg definition for {type_name!r}{needed}; looked in:\n  {where}\n"
            "Install the interface package, or add the install prefix that provides it to "
            "AMENT_PREFIX_PATH (colon separated), or pass the definition text explicitly.")
    text = _read_text(path)
    package = normalize_type_name(type_name)[0]
    try:
        return text, msg_dependencies(text, package)
    except MessageDefinitionSyntaxError as exc:
        raise MessageDefinitionSyntaxError(f"{path}: {exc}") from None


_MAX_DEPTH = 50  # rosbag2's MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH


@functools.lru_cache(maxsize=512)
def _definition_cached(type_name: str, prefixes: tuple[Path, ...]) -> str:
    seen: set[str] = set()
    cache: dict[str, tuple[str, list[str]]] = {}

    def spec(name: str) -> tuple[str, list[str]]:
        if name not in cache:
            cache[name] = _load_msg(name, prefixes, type_name)
        return cache[name]

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionSyntaxError(
                f"reached the maximum nesting depth {_MAX_DEPTH} resolving {type_name!r}")
        text, deps = spec(name)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append(f"\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n")
                parts.append(append_recursive(dep, depth - 1))
        return "".join(parts)

    return append_recursive(type_name, _MAX_DEPTH)


def msg_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text rosbag2 writes for ``type_name`` (byte for byte).

    Args:
        type_name: ``pkg/msg/Type`` (or ``pkg/Type``), e.g. ``sensor_msgs/msg/JointState``.

    Raises:
        MessageDefinitionNotFoundError: the type or one of its dependencies has no ``.msg``
            file in any ament prefix (the message lists every path looked at).
        MessageDefinitionSyntaxError: a ``.msg`` file could not be parsed.
        ValueError / TypeError: ``type_name`` is malformed.
    """
    normalize_type_name(type_name)
    return _definition_cached(type_name, ament_prefixes())


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` from its ``<Type>.json``, or ``''`` if unknown.

    This is the hash rosbag2 writes as ``topic_type_hash`` / ``type_description_hash``. An
    absent, unreadable or malformed ``.json`` file gives ``''`` (as rosbag2 records when the
    hash is unknown); a malformed ``type_name`` raises ``ValueError``.
    """
    package, namespace, name = normalize_type_name(type_name)
    path, _ = find_interface_file(type_name, ".json")
    if path is None:
        return ""
    full_name = f"{package}/{namespace}/{name}"
    try:
        with open(path, encoding="utf-8") as handle:
            entries = json.load(handle).get("type_hashes", [])
        for entry in entries:
            if entry.get("type_name") == full_name:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError, AttributeError, TypeError):
        return ""
    return ""
