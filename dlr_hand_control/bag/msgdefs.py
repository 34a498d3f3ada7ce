"""Message definitions (ros2msg text and RIHS01 hash) for the MCAP schemas of recorded topics.

An MCAP file of the ``ros2`` profile stores, per message type, one Schema record whose data is
the ``ros2msg`` text of the type followed by the text of every type it depends on, each after a
line of 80 ``=`` and ``MSG: <pkg>/<Name>`` (the format rosbag2 writes). Readers that do not know
the type (Foxglove, ``mcap-ros2-support``, rosbags) decode messages from that text alone.

Source, in this order:

1. The interface files installed with the message packages: ``<prefix>/share/<pkg>/msg/<Name>.msg``
   for every prefix in ``AMENT_PREFIX_PATH`` and the running interpreter's prefix (the PyPI ROS
   wheels install them there). These are exactly the definitions the publishers were built from.
2. The typestore bundled with rosbags for ROS 2 Jazzy, for types whose ``.msg`` is not installed.

Both are parsed by rosbags' typesys, which also computes the RIHS01 type hash that rosbag2
metadata calls ``type_description_hash``.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from .errors import MessageDefinitionError

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from rosbags.typesys.store import Typestore


class MessageDefinition(NamedTuple):
    """The schema of one message type as MCAP and rosbag2 store it."""

    msgtype: str
    """Type name in ROS 2 form, e.g. ``sensor_msgs/msg/JointState``."""
    text: str
    """ros2msg text of the type and its dependencies (MCAP ``ros2msg`` schema encoding)."""
    rihs01: str
    """RIHS01 type description hash (``RIHS01_<64 hex>``)."""
    source: str
    """Where the definition came from: ``installed`` or ``rosbags``."""


def default_prefixes() -> tuple[Path, ...]:
    """Install prefixes searched for ``share/<pkg>/msg/*.msg``: AMENT_PREFIX_PATH, sys.prefix."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    seen: list[Path] = []
    for prefix in prefixes:
        if prefix not in seen:
            seen.append(prefix)
    return tuple(seen)


def _referenced_types(fields: Iterable[tuple[str, Any]]) -> list[str]:
    """Names of the message types referenced by the parsed fields of one type."""
    names: list[str] = []
    for _, desc in fields:
        node: Any = desc
        while node[0] in {Nodetype.ARRAY, Nodetype.SEQUENCE}:
            node = node[1][0]
        if node[0] == Nodetype.NAME:
            names.append(node[1])
    return names


class MessageDefinitionSource:
    """Resolves and caches :class:`MessageDefinition` by type name; safe to share across threads.

    Args:
        prefixes: Install prefixes to search (default :func:`default_prefixes`).
        use_installed: Read installed ``.msg`` files first (default); ``False`` uses only the
            typestore bundled with rosbags.
    """

    def __init__(
        self, prefixes: Sequence[Path] | None = None, *, use_installed: bool = True
    ) -> None:
        self._prefixes = tuple(prefixes) if prefixes is not None else default_prefixes()
        self._use_installed = use_installed
        self._installed: Typestore = get_typestore(Stores.EMPTY)
        self._bundled: Typestore | None = None
        self._cache: dict[str, MessageDefinition] = {}
        self._lock = threading.Lock()

    def get(self, msgtype: str) -> MessageDefinition:
        """Return the definition of ``msgtype`` (``pkg/msg/Name``; ``pkg/Name`` is accepted).

        Raises:
            MessageDefinitionError: Neither the installed files nor rosbags know the type.
        """
        msgtype = normalize_msgtype(msgtype)
        with self._lock:
            cached = self._cache.get(msgtype)
            if cached is not None:
                return cached
            definition = self._resolve(msgtype)
            self._cache[msgtype] = definition
            return definition

    def _resolve(self, msgtype: str) -> MessageDefinition:
        problems: list[str] = []
        if self._use_installed:
            try:
                self._load_installed(msgtype)
                return self._definition(self._installed, msgtype, 'installed')
            except (MessageDefinitionError, TypesysError, KeyError) as err:
                problems.append(f'installed interfaces: {err}')
        if self._bundled is None:
            self._bundled = get_typestore(Stores.ROS2_JAZZY)
        if msgtype in self._bundled.types:
            return self._definition(self._bundled, msgtype, 'rosbags')
        problems.append('not in the rosbags ROS 2 Jazzy typestore')
        msg = f'no message definition for {msgtype}: {"; ".join(problems)}'
        raise MessageDefinitionError(msg)

    def _load_installed(self, msgtype: str) -> None:
        """Register ``msgtype`` and its dependencies from installed ``.msg`` files."""
        pending = [msgtype]
        while pending:
            name = pending.pop()
            if name in self._installed.types:
                continue
            path = self._find_msg_file(name)
            types = get_types_from_msg(path.read_text(encoding='utf-8'), name)
            self._installed.register(types)
            for _, fields in types.values():
                pending.extend(n for n in _referenced_types(fields)
                               if n not in self._installed.types)

    def _find_msg_file(self, msgtype: str) -> Path:
        package, _, name = msgtype.split('/')
        for prefix in self._prefixes:
            path = prefix / 'share' / package / 'msg' / f'{name}.msg'
            if path.is_file():
                return path
        searched = ', '.join(str(p) for p in self._prefixes)
        msg = f'{package}/msg/{name}.msg not found under share/ of {searched}'
        raise MessageDefinitionError(msg)

    @staticmethod
    def _definition(store: Typestore, msgtype: str, source: str) -> MessageDefinition:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        return MessageDefinition(msgtype, text, store.hash_rihs01(msgtype), source)


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``; anything else is an error."""
    parts = msgtype.split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts) and parts[1] == 'msg':
        return msgtype
    msg = f'{msgtype!r} is not a message type name (expected pkg/msg/Name)'
    raise MessageDefinitionError(msg)
