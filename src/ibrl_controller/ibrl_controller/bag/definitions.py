"""Message definitions for MCAP schemas, resolved from installed .msg files (no ROS CLI).

rosbag2's MCAP storage embeds, per type, the type's own .msg text followed by the text of every
type it depends on (recursively, each once, in sorted order), each introduced by a delimiter
line of 80 '=' and `MSG: pkg/Type`. This module builds exactly that text from
`<prefix>/share/<pkg>/msg/<Type>.msg` under AMENT_PREFIX_PATH, which is where colcon (and the
ROS wheels) install them, so custom types such as ibrl_msgs are self-describing in the bag.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from pathlib import Path

DELIMITER = "=" * 80 + "\n"
PRIMITIVE_TYPES = frozenset(
    {
        *("bool", "byte", "char", "float32", "float64", "string", "wstring"),
        *("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"),
    }
)
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$")
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No .msg file for a type under any prefix of AMENT_PREFIX_PATH."""


def split_type(type_name: str) -> tuple[str, str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'msg', 'Type'); ValueError for anything else."""
    match = _TYPE_NAME.match(type_name.strip())
    if not match:
        raise ValueError(f"type name {type_name!r} is not of the form pkg/msg/Type")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def normalize_type(type_name: str) -> str:
    """The rosbag2 spelling of a type name: 'pkg/msg/Type'."""
    return "/".join(split_type(type_name))


def ament_prefixes(prefixes: Sequence[str | os.PathLike] | None = None) -> list[Path]:
    """The install prefixes searched for share/<pkg>/msg (AMENT_PREFIX_PATH by default)."""
    if prefixes is None:
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) for p in prefixes]


def definition_file(
    type_name: str, suffix: str = ".msg", prefixes: Sequence[str | os.PathLike] | None = None
) -> Path:
    """Path of the installed interface file of `type_name` (first prefix wins, like ament)."""
    package, namespace, name = split_type(type_name)
    searched = ament_prefixes(prefixes)
    for prefix in searched:
        path = prefix / "share" / package / namespace / f"{name}{suffix}"
        if path.is_file():
            return path
    where = ", ".join(str(p) for p in searched) or "(AMENT_PREFIX_PATH is empty)"
    raise DefinitionNotFoundError(
        f"no {namespace}/{name}{suffix} of package {package!r} under {where}; "
        "is the package installed and AMENT_PREFIX_PATH set (source scripts/env.sh)?"
    )


def field_types(text: str, package: str) -> set[str]:
    """Non-primitive field types a .msg text refers to, as 'pkg/Type' (constants skipped)."""
    deps: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # a constant (TYPE NAME=VALUE) has no dependency beyond a primitive
        ftype = re.sub(r"\[.*\]$", "", parts[0])  # drop array bounds: T[], T[3], T[<=3]
        ftype = ftype.split("<=", 1)[0]  # bounded strings: string<=10
        if ftype in PRIMITIVE_TYPES:
            continue
        deps.add(ftype if "/" in ftype else f"{package}/{ftype}")
    return deps


def full_definition(type_name: str, prefixes: Sequence[str | os.PathLike] | None = None) -> str:
    """The rosbag2 'ros2msg' schema text of `type_name`, dependencies included.

    Raises DefinitionNotFoundError when the type or one of its dependencies is not installed.
    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"message definition of {type_name!r} nests too deeply")
        package, _, _ = split_type(name)
        text = definition_file(name, ".msg", prefixes).read_text(encoding="utf-8")
        result = text
        for dep in sorted(field_types(text, package)):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return result

    return append(type_name, _MAX_DEPTH)


def type_hash(type_name: str, prefixes: Sequence[str | os.PathLike] | None = None) -> str:
    """The RIHS01 type description hash from the installed <Type>.json, or '' if absent."""
    try:
        path = definition_file(type_name, ".json", prefixes)
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
    except (DefinitionNotFoundError, OSError, KeyError, ValueError):
        return ""
    wanted = normalize_type(type_name)
    for entry in hashes:
        if entry.get("type_name") == wanted:
            return str(entry.get("hash_string", ""))
    return ""
