"""Custom tracks from YAML: the example file loads; malformed files fail with clear messages."""

from pathlib import Path

import pytest

from highway_sim.simulator import SimConfig, Simulator
from highway_sim.track import load_track_yaml

EXAMPLE = Path(__file__).resolve().parents[1] / "config" / "tracks" / "example_loop.yaml"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "t.yaml"
    p.write_text(text)
    return p


def test_example_track_loads_closes_and_drives():
    t = load_track_yaml(EXAMPLE)
    assert t.name == "example_loop" and t.closed
    assert t.length == pytest.approx(2 * 600 + 2 * 300 + 4 * (80 + 100 * 1.1707963), rel=1e-6)
    assert t.curvature_at(650.0) == pytest.approx(0.01)
    sim = Simulator(SimConfig(track=str(EXAMPLE), max_trial_time=20.0), seed=0)
    obs = sim.reset()
    assert obs.track == "example_loop"


def test_open_track_without_closure(tmp_path):
    p = write(
        tmp_path,
        "closed: false\nsegments:\n  - {type: straight, length: 100}\n"
        "  - {type: clothoid, length: 30, curvature_end: -0.02}\n"
        "  - {type: arc, radius: 50, angle_deg: -30}\n",
    )
    t = load_track_yaml(p)
    assert t.name == "t" and not t.closed
    assert t.curvature_at(115.0) == pytest.approx(-0.01)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("segments: []\n", "non-empty list"),
        ("name: x\n", "missing field 'segments'"),
        ("segments:\n  - {type: straight}\n", r"segment 0 \(straight\): missing field 'length'"),
        (
            "segments:\n  - {type: straight, length: 10}\n"
            "  - {type: arc, radius: abc, angle_deg: 3}\n",
            r"segment 1 \(arc\): field 'radius' must be a finite number",
        ),
        (
            "segments:\n  - {type: straight, length: -5}\n",
            r"segment 0 \(straight\): field 'length' must be > 0",
        ),
        ("segments:\n  - {type: spiral, length: 5}\n", "segment 0: field 'type' must be one of"),
        ("segments:\n  - {type: arc, radius: 0, angle_deg: 10}\n", "'radius' must be non-zero"),
        (
            "segments:\n  - {type: clothoid, length: 5}\n",
            r"segment 0 \(clothoid\): missing field 'curvature_end'",
        ),
        (
            "segments:\n  - {type: straight, length: 5, width: 3}\n",
            r"segment 0 \(straight\): unknown field\(s\) \['width'\]",
        ),
        ("segments:\n  - [straight, 5]\n", "segment 0: must be a mapping"),
        ("segments:\n  - {type: straight, length: 500}\n", "is closed but its end is 500.000 m"),
        ("closed: yes please\nsegments: []\n", "'closed' must be true or false"),
        ("segments: [\n", "not valid YAML"),
        ("- 1\n- 2\n", "top level must be a mapping"),
        ("speed: 3\nsegments:\n  - {type: straight, length: 5}\n", "unknown top-level field"),
    ],
)
def test_malformed_track_files_fail_clearly(tmp_path, body, message):
    p = write(tmp_path, body)
    with pytest.raises(ValueError, match=message) as info:
        load_track_yaml(p)
    assert str(p) in str(info.value)  # the message names the file
