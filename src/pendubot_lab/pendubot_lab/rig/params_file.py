"""ROS parameter files (``--params-file``): reading the values they give each node, writing one.

The layout is ROS's: each top-level key names a node, fully qualified (``/rig2/pendubot_sim``),
relative to the root (``pendubot_sim``) or with the wildcards ``*`` (one name) and ``**``
(any names, ``/**`` every node), and holds ``ros__parameters`` (a namespace may also be a
key of its own above the node's); nested keys under ``ros__parameters`` are joined with
``.`` (``law: {mu: 0.15}`` is ``law.mu``)::

    /pendubot_sim:
      ros__parameters:
        hidden_torque: 0.3

`params_files` finds the files in ROS arguments, `read_params_file` reads one (ValueError,
naming the file and what is wrong, for one that is not of that layout), `values_for` gives
what the files set for one node as rcl applies them (in order, the later file winning),
and `dump_text` writes the layout for a node's values.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
import re
from typing import Any

import yaml

#: The key under a node's name that holds its parameters.
PARAMETERS_KEY = 'ros__parameters'
#: The ROS arguments that name a parameter file.
PARAMS_FILE_ARGS = ('--params-file',)

#: A parameter file's content: node name pattern -> parameter name -> value.
NodeValues = dict[str, dict[str, Any]]


def params_files(ros_args: Sequence[str]) -> list[str]:
    """The files the ``--params-file FILE`` arguments of ``ros_args`` name, in order."""
    return [ros_args[i + 1] for i, arg in enumerate(ros_args[:-1]) if arg in PARAMS_FILE_ARGS]


def _flatten(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _nodes(tree: Mapping[str, Any], prefix: str, where: str) -> NodeValues:
    found: NodeValues = {}
    for key, value in tree.items():
        name = f'{prefix}/{str(key).strip("/")}' if prefix else str(key)
        if not isinstance(value, Mapping):
            raise ValueError(f'{where}: {name} must hold {PARAMETERS_KEY} (or the nodes of a '
                             f'namespace), not {value!r}')
        if PARAMETERS_KEY in value:
            params = value[PARAMETERS_KEY]
            if not isinstance(params, Mapping):
                raise ValueError(f'{where}: {name}: {PARAMETERS_KEY} must map names to '
                                 f'values, not {params!r}')
            found.setdefault(name, {}).update(_flatten(params))
        else:
            found.update(_nodes(value, name, where))
    return found


def read_params_file(path: str | Path) -> NodeValues:
    """node name pattern -> parameter name -> value, as the file at ``path`` gives them;
    ValueError naming the file for one that cannot be read or is not of the layout."""
    try:
        tree = yaml.safe_load(Path(path).read_text())
    except OSError as err:
        raise ValueError(f'{path}: cannot be read ({err.strerror or err})') from None
    except yaml.YAMLError as err:
        raise ValueError(f'{path}: not YAML ({str(err).splitlines()[0]})') from None
    if not isinstance(tree, Mapping) or not tree:
        raise ValueError(f'{path}: must map node names to {PARAMETERS_KEY}')
    return _nodes(tree, '', str(path))


def _pattern(name: str) -> re.Pattern[str]:
    """The fully qualified node names that the key ``name`` matches (rcl's rules)."""
    parts = []
    for token in name.lstrip('/').split('/'):
        if token == '**':
            parts.append('(?:/[^/]+)*')
        else:
            parts.append('/' + ''.join('[^/]*' if c == '*' else re.escape(c) for c in token))
    return re.compile(''.join(parts))


def matches(key: str, fqn: str) -> bool:
    """Whether a parameter file's node key applies to the node of fully qualified name
    ``fqn``."""
    return _pattern(key).fullmatch(fqn) is not None


def node_name(namespace: str, node: str) -> str:
    """The fully qualified name of ``node`` in ``namespace`` (``/rig2/pendubot_sim``)."""
    namespace = namespace.strip('/')
    return f'/{namespace}/{node}' if namespace else f'/{node}'


def values_for(files: Iterable[NodeValues], fqn: str) -> dict[str, Any]:
    """What ``files`` (in order) set for the node of fully qualified name ``fqn``."""
    out: dict[str, Any] = {}
    for content in files:
        for key, values in content.items():
            if matches(key, fqn):
                out.update(values)
    return out


def dump_text(nodes: Mapping[str, Mapping[str, Any]]) -> str:
    """The parameter file of ``nodes`` (fully qualified name -> parameter -> value), names
    sorted; tuples are written as lists, floats so that they read back as floats."""
    tree = {name: {PARAMETERS_KEY: {k: list(v) if isinstance(v, tuple) else v
                                    for k, v in sorted(values.items())}}
            for name, values in nodes.items()}
    return yaml.dump(tree, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     width=99)


class _Dumper(yaml.SafeDumper):
    """Block style, but a list of values on one line (``viscous: [0.0, 0.0]``)."""


_Dumper.add_representer(list, lambda dumper, value: dumper.represent_sequence(
    'tag:yaml.org,2002:seq', value, flow_style=True))
