"""rosbag2-compatible MCAP bags (ROS 2 Jazzy layout), written and read without ROS.

* :mod:`.schema`   ``msg_definition`` / ``type_hash``: the ``ros2msg`` schema text and
  RIHS01 hash rosbag2 records, from the installed interface files (ament prefixes).
* :mod:`.qos`      ``QosProfile``: the ``offered_qos_profiles`` rosbag2 v9 records.
* :mod:`.writer`   ``BagWriter``: ``<dir>/metadata.yaml`` + ``<dir>/<dir>_N.mcap``.
* :mod:`.reader`   ``open_bag`` / ``bag_info``: tolerant reading (raw CDR or decoded).
* :mod:`.recover`  ``reindex``: rebuild ``metadata.yaml`` (and finish the files) after a crash.

Nothing in this package imports rclpy.
"""

import importlib
from typing import Any

# Names are imported lazily (PEP 562) so that ``python -m aedist_ros.bag.reader`` and
# ``python -m aedist_ros.bag.recover`` do not import their own module twice.
_EXPORTS = {
    "BagExistsError": "errors", "BagReadError": "errors",
    "MessageDefinitionNotFoundError": "errors", "MessageDefinitionSyntaxError": "errors",
    "UnknownTopicError": "errors", "WriterClosedError": "errors",
    "DURATION_DEFAULT": "qos", "DURATION_INFINITE": "qos", "QosProfile": "qos",
    "QosTime": "qos", "dump_qos_profiles": "qos",
    "Bag": "reader", "BagMessage": "reader", "DecodedBagMessage": "reader",
    "ReadReport": "reader", "bag_info": "reader", "open_bag": "reader",
    "ReindexReport": "recover", "reindex": "recover",
    "msg_definition": "schema", "type_hash": "schema",
    "BagWriter": "writer", "TopicStats": "writer",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import an exported name from its submodule on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
