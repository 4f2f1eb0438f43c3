"""
Recording topics to an MCAP file that Foxglove and rosbag2 open, and reading them back.

rosbag2's own writer is not available from PyPI; this writes the same layout with the
``mcap`` library: one ``ros2msg`` schema per message type (its ``.msg`` text with the
definitions it depends on appended, as rosbag2 does) and CDR-serialised messages.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
import re
import sys
from typing import Any, Iterator

from mcap.reader import make_reader
from mcap.writer import Writer
from rclpy.serialization import deserialize_message, serialize_message

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_SEPARATOR = '=' * 80


def _share_directories() -> list[Path]:
    prefixes = [Path(sys.prefix)] + [Path(entry) for entry in
                                     os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                                     if entry]
    return [prefix / 'share' for prefix in prefixes]


def _message_file(package: str, name: str) -> Path:
    for share in _share_directories():
        candidate = share / package / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f'no definition of {package}/msg/{name} under '
                            + ', '.join(str(share) for share in _share_directories()))


def _dependencies(package: str, text: str) -> list[tuple[str, str]]:
    """List the message types a ``.msg`` text refers to, as ``(package, name)``."""
    found = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2:
            continue
        field_type = re.sub(r'(\[.*\]|<=\d+)$', '', tokens[0])
        if field_type in _PRIMITIVES:
            continue
        if field_type == 'Header':
            found.append(('std_msgs', 'Header'))
        elif '/' in field_type:
            found.append((field_type.split('/')[0], field_type.split('/')[-1]))
        else:
            found.append((package, field_type))
    return found


def message_definition(type_name: str) -> str:
    """Return the ``ros2msg`` schema of ``pkg/msg/Type`` with its dependencies appended."""
    package, _, name = type_name.split('/')
    main = _message_file(package, name).read_text()
    seen, order, queue = {(package, name)}, [], _dependencies(package, main)
    while queue:
        dependency = queue.pop(0)
        if dependency in seen:
            continue
        seen.add(dependency)
        text = _message_file(*dependency).read_text()
        order.append((dependency, text))
        queue.extend(_dependencies(dependency[0], text))
    parts = [main]
    for (dep_package, dep_name), text in order:
        parts.append(f'{_SEPARATOR}\nMSG: {dep_package}/{dep_name}\n{text}')
    return '\n'.join(parts)


def _type_name(message) -> str:
    module = type(message).__module__.split('.')[0]
    return f'{module}/msg/{type(message).__name__}'


def message_class(type_name: str) -> type:
    """Return the Python class of ``pkg/msg/Type``; ``ValueError`` when it is not installed."""
    package, _, name = type_name.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name} is not installed') from None


def read_messages(path: str | Path) -> Iterator[tuple[str, Any, int]]:
    """
    Yield ``(topic, message, log_time_ns)`` of an MCAP file in log-time order.

    Channels whose type is not installed here are skipped: a recording may hold messages of
    packages this machine lacks.
    """
    classes: dict[str, type | None] = {}
    with open(path, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            if schema.name not in classes:
                try:
                    classes[schema.name] = message_class(schema.name)
                except ValueError:
                    classes[schema.name] = None
            if classes[schema.name] is not None:
                yield (channel.topic, deserialize_message(message.data, classes[schema.name]),
                       message.log_time)


class McapRecorder:
    """Appends ROS messages to an MCAP file; call :meth:`close` to finish it."""

    def __init__(self, path: str | Path) -> None:
        self._stream = open(path, 'wb')
        self._writer = Writer(self._stream)
        self._writer.start(profile='ros2', library='visual_tracking')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def record(self, topic: str, message, log_time_ns: int) -> None:
        """Write ``message`` received on ``topic`` at ``log_time_ns`` (ns)."""
        type_name = _type_name(message)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, 'ros2msg', message_definition(type_name).encode())
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic, 'cdr', self._schemas[type_name])
        self._writer.add_message(self._channels[topic], log_time_ns,
                                 serialize_message(message), log_time_ns)

    def close(self) -> None:
        """Write the summary and close the file."""
        self._writer.finish()
        self._stream.close()
