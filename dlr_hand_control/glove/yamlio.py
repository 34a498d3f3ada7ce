"""YAML loading that remembers where each value came from, so errors can name file and line.

PyYAML's ``safe_load`` forgets positions and silently keeps the last of duplicate keys. Glove
profiles and calibrations are edited by hand, so :func:`load_yaml` keeps the line of every key
and rejects duplicates; :class:`YamlDoc.where` formats ``file:line: dotted.key`` for messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from dlr_hand_control.glove.errors import GloveFileError

if TYPE_CHECKING:
    from collections.abc import Mapping

Key = tuple[str | int, ...]


@dataclass(frozen=True)
class YamlDoc:
    """A parsed YAML file with the 1-based line of every mapping key and sequence item."""

    path: Path
    data: Any
    lines: Mapping[Key, int]

    def where(self, key: Key) -> str:
        """``file:line: a.b[2].c`` for ``key`` (the line of its closest recorded ancestor)."""
        probe = tuple(key)
        while probe and probe not in self.lines:
            probe = probe[:-1]
        line = self.lines.get(probe, 1)
        return f'{self.path}:{line}: {format_key(key)}' if key else f'{self.path}:{line}'

    def error(self, key: Key, rule: str) -> GloveFileError:
        """A :class:`GloveFileError` naming file, line, key and the rule that was broken."""
        return GloveFileError(f'{self.where(key)}: {rule}')


def format_key(key: Key) -> str:
    """Dotted key path with list indices in brackets: ``sensors[3].range``."""
    out = ''
    for part in key:
        if isinstance(part, int):
            out += f'[{part}]'
        else:
            out += f'.{part}' if out else str(part)
    return out


def load_yaml(path: str | Path) -> YamlDoc:
    """Read ``path`` as YAML, keeping line numbers; duplicate keys and syntax errors raise.

    Raises:
        GloveFileError: the file is missing, unreadable, not valid YAML, or has a duplicate key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        msg = f'{path}: cannot read: {err.strerror or err}'
        raise GloveFileError(msg) from err
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        lines: dict[Key, int] = {}
        data = _convert(loader, node, (), lines, path) if node is not None else None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(err, 'problem', None) or str(err)
        msg = f'{path}:{line}: invalid YAML: {problem}'
        raise GloveFileError(msg) from err
    finally:
        loader.dispose()
    return YamlDoc(path=path, data=data, lines=lines)


def _convert(
    loader: yaml.SafeLoader, node: yaml.Node, key: Key, lines: dict[Key, int], path: Path
) -> Any:
    lines.setdefault(key, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            name = loader.construct_object(key_node, deep=True)
            if not isinstance(name, str):
                name = str(name)
            if name in out:
                msg = (f'{path}:{key_node.start_mark.line + 1}: {format_key((*key, name))}: '
                       'duplicate key')
                raise GloveFileError(msg)
            child = (*key, name)
            lines[child] = key_node.start_mark.line + 1
            out[name] = _convert(loader, value_node, child, lines, path)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [
            _convert(loader, item, (*key, index), lines, path)
            for index, item in enumerate(node.value)
        ]
    return loader.construct_object(node, deep=True)
