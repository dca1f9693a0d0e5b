"""What the recorder records and where: topic selection and bag folder naming (no ROS)."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path


@dataclass(frozen=True)
class TopicFilter:
    """Record a topic if it is listed in `topics` or fully matches one of `patterns` (every
    topic when both are empty), unless it fully matches one of `exclude`."""

    topics: tuple[str, ...] = ()
    patterns: tuple[re.Pattern, ...] = ()
    exclude: tuple[re.Pattern, ...] = ()

    @classmethod
    def build(
        cls, topics: Iterable[str] = (), patterns: Iterable[str] = (), exclude: Iterable[str] = ()
    ) -> TopicFilter:
        """From strings; empty entries are ignored; a bad regex raises ValueError naming it."""

        def compile_all(field: str, items: Iterable[str]) -> tuple[re.Pattern, ...]:
            out = []
            for item in items:
                if not item:
                    continue
                try:
                    out.append(re.compile(item))
                except re.error as exc:
                    raise ValueError(
                        f"{field}: invalid regular expression {item!r}: {exc}"
                    ) from exc
            return tuple(out)

        names = tuple(t for t in topics if t)
        for t in names:
            if not t.startswith("/"):
                raise ValueError(f"topics: {t!r} is not an absolute topic name (starts with /)")
        return cls(names, compile_all("regex", patterns), compile_all("exclude", exclude))

    def matches(self, topic: str) -> bool:
        if any(p.fullmatch(topic) for p in self.exclude):
            return False
        if not self.topics and not self.patterns:
            return True
        return topic in self.topics or any(p.fullmatch(topic) for p in self.patterns)


def bag_folder(output_dir: str | Path, prefix: str, when: datetime | None = None) -> Path:
    """`<output_dir>/<prefix>_YYYYmmdd_HHMMSS`, with `_2`, `_3`... if that already exists."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]*", prefix):
        raise ValueError(f"name_prefix {prefix!r} may hold only letters, digits, '_', '.', '-'")
    stamp = (when or datetime.now()).strftime("%Y%m%d_%H%M%S")
    base = Path(output_dir) / (f"{prefix}_{stamp}" if prefix else stamp)
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}_{n}")
    return path
