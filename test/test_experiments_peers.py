"""bench/experiments/peers.py --smoke and forgetting.py --smoke: tuning, evaluation, the SB3 and
IBRL learner runs with greedy evaluation, tables, plots and raw data, end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "bench" / "experiments"


def _run(script: str, out: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(EXP / script), "--smoke", "--workers", "2", "--out-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def _png(path: Path) -> None:
    assert path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_peers_smoke(tmp_path):
    _run("peers.py", tmp_path)
    for stem in ("peers_classic", "peers_learners"):
        _png(tmp_path / f"{stem}.png")

    # classic: one row per track x speed, a cell per controller, and the tuned gains
    md = (tmp_path / "peers_classic.md").read_text()
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in md.splitlines()
        if line.startswith("| ") and line.split("|")[1].strip() in ("oval", "winding")
    ]
    assert {(r[0], r[1]) for r in rows} == {("oval", "25"), ("winding", "25")}
    for r in rows:
        assert len(r) == 6
        for cell in r[2:]:
            whole, late = (float(x) for x in cell.split(" / "))
            assert late >= 0.0 and 0.0 < whole < 200.0  # cm
    data = json.loads((tmp_path / "peers_classic.json").read_text())
    assert sorted(t["name"] for t in data["tuned"]) == ["lqr", "pure_pursuit", "stanley"]
    for t in data["tuned"]:
        assert set(t["gains"]) == set(t["start"]) and t["trials"] == 1
    assert sorted(e["name"] for e in data["evals"]) == [
        "handcoded", "lqr", "pure_pursuit", "stanley"
    ]  # fmt: skip

    # learners: every run evaluated at 0 steps and then at increasing step counts; the
    # threshold column is a step count or says it was not reached
    data = json.loads((tmp_path / "peers_learners.json").read_text())
    assert sorted(r["name"] for r in data["runs"]) == ["ibrl", "sac", "td3"]
    assert data["handcoded_cost"] > 0.0
    for r in data["runs"]:
        steps = [c["steps"] for c in r["curve"]]
        assert steps[0] == 0 and steps == sorted(steps) and steps[-1] >= 400
        assert all(c["cost"] > 0.0 and math.isfinite(c["cost"]) for c in r["curve"])
    md = (tmp_path / "peers_learners.md").read_text()
    seed_rows = [line for line in md.splitlines() if line.startswith("| ") and "| 0 |" in line]
    assert len(seed_rows) == 3
    for line in seed_rows:
        cell = line.split("|")[3].strip()
        assert cell.startswith("not reached in") or int(cell) > 0


def test_forgetting_smoke(tmp_path):
    _run("forgetting.py", tmp_path)
    _png(tmp_path / "forgetting_simple.png")
    data = json.loads((tmp_path / "forgetting_simple.json").read_text())
    assert sorted(r["name"] for r in data["runs"]) == ["ibrl", "sac"]
    for r in data["runs"]:
        phases = [c["phase"] for c in r["curve"]]
        assert phases == sorted(phases) and set(phases) == {"A", "B"}  # A, then B
        steps = [c["steps"] for c in r["curve"]]
        assert steps == sorted(steps) and steps[-1] >= 400
        after_a = [c for c in r["curve"] if c["phase"] == "A"][-1]["cost_a"]
        after_b = r["curve"][-1]["cost_a"]
        assert math.isclose(data["summary"][r["name"]]["drop"][0], after_b / after_a)
    md = (tmp_path / "forgetting_simple.md").read_text()
    assert "drop after B / after A" in md and "geo. mean" in md


def test_peers_schedule_trains_and_evaluates_on_every_figure4_cell():
    """--schedule: the learner's trials cycle Figure 4's 9 cells (tracks fastest, as
    figure4.py trains) and every greedy evaluation covers all of them."""
    import peers

    argv = ["--part", "learners", "--schedule", "--smoke", "--learners", "ibrl"]
    args = peers.learner_args(peers.f4.resolve_configs(peers.parse_args(argv)))
    args.trial_time = 2.0
    assert args.cells == [(t, v) for v in (15.0, 25.0, 35.0)
                          for t in ("figure_eight", "oval", "winding")]  # fmt: skip
    args.steps = 9 * 20  # nine 2 s trials of 0.1 s steps
    out = peers.learner_job("ibrl", 0, args)
    cells = [(e["track"], e["speed"]) for e in out["episodes"]]
    assert cells[:9] == args.cells
    # the greedy cost is a sum over the nine cells' trials: it exceeds any one cell's cost
    one = peers.greedy_cost(args, peers.f4._handcoded(), args.cells[:1])[0]
    nine = peers.greedy_cost(args, peers.f4._handcoded(), args.cells)[0]
    assert nine > one > 0.0


def test_sac_in_the_controllers_space_sees_and_acts_like_ibrl():
    """--sb3-space controller with the lane_rate file: SAC observes the controller's scaled
    features (y, dy/dt) and its action, a lateral acceleration, is turned into a tyre angle by
    the controller's own conversion, in training (the env wrapper) and in evaluation (SB3Agent)."""
    import peers

    argv = ["--part", "learners", "--smoke", "--learners", "sac", "--sb3-space", "controller",
            "--config", str(ROOT / "config" / "ibrl_lane_rate.yaml")]  # fmt: skip
    args = peers.learner_args(peers.f4.resolve_configs(peers.parse_args(argv)))
    args.trial_time = 2.0
    space = peers.ControllerSpace(args.controller_params)
    env = peers.controller_space_env(peers.scaled_env("oval", 25.0, 2.0), space)
    obs, _ = env.reset(seed=1)
    raw = env.unwrapped.sim.observation
    assert obs.shape == (2,) and np.allclose(obs, space.core.features(raw) / [2.0, 1.0])
    box = space.core.cfg.lateral_acceleration_range
    expected = space.core.command_from_action(raw, np.array([box]))[0]  # full right
    env.step(np.array([1.0], np.float32))
    # to float32 resolution: the wrapped env's action space is float32
    assert env.unwrapped.sim.observation.steering_angle == pytest.approx(expected, rel=1e-7)
    out = peers.learner_job("sac", 0, args)
    assert out["curve"][-1]["steps"] >= 400 and math.isfinite(out["curve"][-1]["cost"])
