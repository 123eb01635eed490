"""Reading the project's YAML files strictly: a key given twice is an error, not the last one.

PyYAML's ``safe_load`` silently keeps the last of two equal keys in a mapping,
so a scenario with ``seed: 1`` and later ``seed: 2`` would run with seed 2
and nobody would notice.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from wifi_nmpc_common.errors import ConfigError


class _StrictLoader(yaml.SafeLoader):
    """A SafeLoader refusing duplicate mapping keys."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: set[Any] = set()
    for key_node, _value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in seen
        except TypeError:  # an unhashable key: the base constructor reports it
            continue
        if duplicate:
            line = key_node.start_mark.line + 1
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (line {line})", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
    _construct_mapping,
)


def load_yaml_text(text: str, source: str) -> Any:
    """Parse YAML ``text``; duplicate keys and syntax errors raise naming ``source``."""
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as error:
        raise ConfigError(source, f"is not valid YAML: {' '.join(str(error).split())}") from None


def load_yaml_file(path: Path) -> Any:
    """Read and parse YAML file ``path`` strictly (see :func:`load_yaml_text`)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise ConfigError(str(path), f"cannot be read: {reason}") from None
    return load_yaml_text(text, str(path))
