"""YAML from files nobody vouches for: ``yaml.SafeLoader`` (no Python objects), plus bounds
the safe loader lacks.

* Aliases: a 1 KB "billion laughs" document expands to 10^9 nodes when anything walks it
  (validation does); the composed document's expanded size is computed first (linear, each
  node once) and refused above ``MAX_NODES``.
* Nesting: deeper than ``MAX_DEPTH`` (or deep enough to exhaust Python's recursion while
  composing) is refused.
"""

from __future__ import annotations

import yaml

from .errors import ConfigError

MAX_NODES = 200_000  # after alias expansion; the default config has about 300
MAX_DEPTH = 64


def _children(node) -> list:
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _expanded(root) -> tuple[int, int]:
    """(nodes after alias expansion, depth) of a composed document, each node visited once."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    stack = [(root, False)]
    on_path: set[int] = set()
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            kids = _children(node)
            size[key] = min(1 + sum(size[id(k)] for k in kids), 10 * MAX_NODES)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            on_path.discard(key)
            continue
        if key in size:
            continue
        if key in on_path:  # a recursive alias (&a [*a]): infinite
            return 10 * MAX_NODES, MAX_DEPTH + 1
        on_path.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if id(k) not in size)
    return size[id(root)], depth[id(root)]


def load(text: str, source: str):
    """The document in ``text`` (``None`` when empty), or ``ConfigError`` naming ``source``."""
    loader = yaml.SafeLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except RecursionError:
            raise ConfigError(f"{source}: nested too deeply (more than {MAX_DEPTH} levels)") from None
        if node is None:
            return None
        nodes, depth = _expanded(node)
        if nodes > MAX_NODES:
            raise ConfigError(f"{source}: its aliases expand to more than {MAX_NODES} values (a YAML alias bomb?); "
                              "write the values out")
        if depth > MAX_DEPTH:
            raise ConfigError(f"{source}: nested too deeply ({depth} levels, at most {MAX_DEPTH})")
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{source}:{where} not valid YAML: {getattr(exc, 'problem', exc)}") from None
    finally:
        loader.dispose()
