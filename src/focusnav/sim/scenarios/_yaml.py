"""Scenario files in YAML: the same tables as the TOML files, parsed safely (PyYAML).

Two YAML habits that would turn a typo into a silently different world are refused or
fixed here: a key given twice (YAML keeps the last one quietly; TOML refuses it) is an
error naming both lines, and numbers in exponent form without a dot (``1e-3``), which
YAML 1.1 reads as strings, are read as numbers, and integers are decimal (``010`` is ten,
not YAML 1.1's octal eight; ``1:30`` is text, not base 60), as in TOML. Timestamps stay
strings, and aliases (``*name``), which let a small file expand exponentially, are refused.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from focusnav._util import ConfigError

_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


#: Integers as YAML 1.2 and TOML read them: decimal (``010`` is ten, not octal eight) or
#: 0x/0o/0b with the prefix; YAML 1.1's base-60 ``1:30`` is text.
_INT = re.compile(
    r"^(?:[-+]?[0-9][0-9_]*|0x_*[0-9a-fA-F][0-9a-fA-F_]*|0o_*[0-7][0-7_]*|0b_*[01][01_]*)$"
)  # at least one digit after a prefix: "0x_" is text


#: Digits beyond which a YAML integer is refused as it is read (the loader's later check
#: names any integer over 2**53, which has 16 digits, with its key path).
_MAX_INT_CHARS = 100


def _int(text: str) -> int:
    t = text.replace("_", "")
    for prefix, base in (("0x", 16), ("0o", 8), ("0b", 2)):
        if t.startswith(prefix):
            return int(t[2:], base)
    return int(t, 10)


def _loader() -> type:
    try:
        import yaml
    except ImportError:  # pragma: no cover - PyYAML is a dependency
        raise ConfigError(
            "YAML scenario files need PyYAML: pip install pyyaml (or write the file as TOML)"
        ) from None

    class Loader(yaml.SafeLoader):
        def compose_node(self, parent: Any, index: Any) -> Any:
            # aliases can make a small file expand exponentially; a world needs none
            if self.check_event(yaml.events.AliasEvent):
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(
                    None, None, "aliases (*name) are not supported in a scenario file", mark
                )
            return super().compose_node(parent, index)

    def mapping(loader: Loader, node: yaml.MappingNode) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<: *anchor`: merged keys may be overridden, as YAML means
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, str):
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"expected a text key, got {key!r}",
                    key_node.start_mark,
                )
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    f"while reading a table (first {key!r} at line {seen[key].line + 1})",
                    node.start_mark,
                    f"key {key!r} given twice",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        loader.flatten_mapping(node)
        return dict(loader.construct_pairs(node, deep=True))

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    # YAML 1.1 reads 1e-3 as a string; a world file means the number.
    resolvers = {
        k: [r for r in v if r[0] != "tag:yaml.org,2002:float"]
        for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    Loader.yaml_implicit_resolvers = resolvers
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
    # dates and times stay text, as nothing in a world is one; integers as YAML 1.2 reads them
    drop = ("tag:yaml.org,2002:timestamp", "tag:yaml.org,2002:int")
    Loader.yaml_implicit_resolvers = {
        k: [r for r in v if r[0] not in drop] for k, v in Loader.yaml_implicit_resolvers.items()
    }
    Loader.add_implicit_resolver("tag:yaml.org,2002:int", _INT, list("-+0123456789"))

    def construct_int(loader: Any, node: Any) -> int:
        text = loader.construct_scalar(node)
        digits = sum(c.isalnum() for c in text)
        if digits > _MAX_INT_CHARS:  # int() of it may be refused; none is meaningful here
            raise yaml.constructor.ConstructorError(
                None, None, f"an integer of {digits} digits is out of range", node.start_mark
            )
        return _int(text)

    Loader.add_constructor("tag:yaml.org,2002:int", construct_int)
    return Loader


def read_yaml(p: Path, text: str) -> dict[str, Any]:
    """The scenario tables of a YAML file's text; errors name the file and the line."""
    import yaml

    try:
        data = yaml.load(text, Loader=_loader())  # a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" (at line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        what = " ".join(str(s) for s in (exc.context, exc.problem) if s)
        raise ConfigError(f"{p}: {what}{where}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: nested too deeply") from None
    if data is None:
        raise ConfigError(f"{p}: the file is empty (expected a scenario: name, world, ...)")
    if not isinstance(data, dict):
        raise ConfigError(
            f"{p}: expected a mapping of scenario tables (name, world, ...) at the top, got "
            f"{type(data).__name__}"
        )
    return data
