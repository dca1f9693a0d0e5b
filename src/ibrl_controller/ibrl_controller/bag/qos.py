"""QoS profiles as rosbag2 (metadata version 9) stores them: plain dicts, enums as lower-case
names, durations as {sec, nsec}. Pure Python: the nodes convert rclpy profiles to and from
these dicts, the writer and reader only carry them."""

from __future__ import annotations

import yaml

# rmw's RMW_DURATION_INFINITE, as rosbag2 writes it
INFINITE = {"sec": 9223372036, "nsec": 854775807}
_INFINITE_NS = INFINITE["sec"] * 1_000_000_000 + INFINITE["nsec"]


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """{sec, nsec} of a duration; anything at or past rmw's infinity is written as infinity."""
    if nanoseconds >= _INFINITE_NS or nanoseconds < 0:
        return dict(INFINITE)
    return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}


def qos_dict(
    *,
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = 0,
    avoid_ros_namespace_conventions: bool = False,
) -> dict:
    """One offered QoS profile in rosbag2's v9 layout (0 durations mean 'unspecified')."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": duration_dict(deadline_ns),
        "lifespan": duration_dict(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": duration_dict(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def dump_profiles(profiles: list[dict]) -> str:
    """YAML string of a profile list, as rosbag2 puts in MCAP channel metadata."""
    if not profiles:
        return ""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def load_profiles(text: str | list | None) -> list[dict]:
    """Profiles from channel metadata or metadata.yaml (a YAML string or an already parsed
    list). Integer enums of older bags (version <= 8) are kept as they are."""
    if not text:
        return []
    if isinstance(text, list):
        return [dict(p) for p in text]
    loaded = yaml.safe_load(text)
    return [dict(p) for p in loaded] if isinstance(loaded, list) else []


def _policy(profile: dict, key: str) -> str:
    value = profile.get(key, "")
    # version <= 8 bags store enums as ints: reliability 1 reliable 2 best_effort,
    # durability 1 transient_local 2 volatile
    ints = {
        "reliability": {1: "reliable", 2: "best_effort"},
        "durability": {1: "transient_local", 2: "volatile"},
    }
    if isinstance(value, int):
        return ints.get(key, {}).get(value, "unknown")
    return str(value).lower()


def adapted_policies(profiles: list[dict]) -> tuple[str, str]:
    """(reliability, durability) a subscriber or a replaying publisher should use to match
    every offered profile, by rosbag2's rule: reliable unless any publisher is best effort,
    transient local only if every publisher is transient local."""
    if not profiles:
        return "reliable", "volatile"
    reliability = (
        "best_effort"
        if any(_policy(p, "reliability") == "best_effort" for p in profiles)
        else "reliable"
    )
    durability = (
        "transient_local"
        if all(_policy(p, "durability") == "transient_local" for p in profiles)
        else "volatile"
    )
    return reliability, durability
