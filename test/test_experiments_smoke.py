"""bench/experiments/figure4.py --smoke: the whole pipeline (parallel seeds, hand-coded
reference, greedy evaluation, table, plot, raw data) runs and writes parseable outputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "experiments" / "figure4.py"


def _table_rows(md: str) -> list[list[str]]:
    rows = []
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("| track"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def test_figure4_smoke_writes_plot_table_and_data(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--smoke", "--out-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    png, md, raw = (tmp_path / f"figure4_simple.{ext}" for ext in ("png", "md", "json"))
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rows = _table_rows(md.read_text())
    cells = [r for r in rows if not r[0].startswith("**")]
    assert {(r[0], r[1]) for r in cells} == {("oval", "25"), ("winding", "25")}
    assert any(r[0] == "**all**" for r in rows)
    for r in cells:
        assert len(r) == 7
        final = float(r[2].split()[0])
        handcoded, ratio = float(r[3]), float(r[4])
        assert final <= 0.0 and handcoded < 0.0
        assert math.isclose(ratio, final / handcoded, rel_tol=0.02, abs_tol=0.01)
        for ttt in r[5:]:
            assert ttt.startswith("not reached") or float(ttt.split()[0]) >= 1

    data = json.loads(raw.read_text())
    runs = data["runs"]
    assert sorted((r["name"], r["seed"]) for r in runs) == [
        ("handcoded", 0),
        ("handcoded", 1),
        ("model_free", 0),
        ("model_free", 1),
    ]
    for r in runs:
        assert [t["trial"] for t in r["trials"]] == [1, 2, 3, 4]
    # the hand-coded controller drives the same trials as the learner: the schedule matches
    by = {(r["name"], r["seed"]): r for r in runs}
    for s in (0, 1):
        learn, ref = by[("model_free", s)]["trials"], by[("handcoded", s)]["trials"]
        assert [(t["track"], t["speed"]) for t in learn] == [(t["track"], t["speed"]) for t in ref]


TABLE1 = ROOT / "bench" / "experiments" / "table1.py"


def test_table1_smoke_complex_dynamics_per_cell(tmp_path):
    """table1.py --smoke: prioritized sweeping and model-free IBRL, one learner per cell, on the
    complex dynamics; the hand-coded controller on the same training trials."""
    proc = subprocess.run(
        [sys.executable, str(TABLE1), "--smoke", "--out-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    png, md, raw = (tmp_path / f"table1_complex.{ext}" for ext in ("png", "md", "json"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rows = [r for r in _table_rows(md.read_text()) if r[0] != "---"]
    controllers = {"hand-coded (feed-forward + PD)", "IBRL + prioritized sweeping",
                   "model-free IBRL"}  # fmt: skip
    assert {(r[0], r[1], r[3]) for r in rows} == {
        (t, v, c) for t, v in (("oval", "25"), ("winding_highway", "45")) for c in controllers
    }
    for r in rows:
        assert len(r) == 10
        assert float(r[4]) < 0.0 and float(r[6]) < 0.0  # rewards are costs
        for share in (r[5], r[7], r[8]):
            assert 0 <= int(share.rstrip("%")) <= 100
    # 45 m/s on the curved highway needs 0.9 g in its tightest curve (docs/simulator.md)
    assert {r[2] for r in rows if r[0] == "winding_highway"} == {"0.90"}

    data = json.loads(raw.read_text())
    assert data["args"]["dynamics"] == "complex"
    runs = data["runs"]
    assert sorted((r["name"], r["cell"], r["seed"]) for r in runs) == sorted(
        (n, c, s)
        for n in ("handcoded", "model_free", "prioritized_sweeping")
        for c in ("oval@25", "winding_highway@45")
        for s in (0, 1)
    )
    by = {(r["name"], r["cell"], r["seed"]): r for r in runs}
    for (name, cell, _seed), r in by.items():
        assert [t["trial"] for t in r["trials"]] == [1, 2, 3]
        assert {f"{t['track']}@{t['speed']:g}" for t in r["trials"]} == {cell}
        assert len(r["final"]) == 1
        if name == "prioritized_sweeping":
            assert set(r["planner"]) == {"updates", "skipped", "model_error"}


def test_workers_build_their_configuration_from_what_the_parent_read(tmp_path):
    """resolve_configs reads the parameter files once (parent process); editing a file
    afterwards does not reach the runs, and the resolved parameters serialise into the JSON."""
    import shutil

    import figure4 as f4

    cfg, planner = tmp_path / "controller.yaml", tmp_path / "planner.yaml"
    shutil.copy(ROOT / "config" / "ibrl_controller.yaml", cfg)
    shutil.copy(ROOT / "config" / "planner.yaml", planner)
    args = f4.parse_args(["--config", str(cfg), "-p", "learner.bandwidth=0.2",
                          "--planner-config", str(planner), "-P", "budget_updates=3"])  # fmt: skip
    with pytest.raises(RuntimeError, match="resolve_configs"):
        f4._core(0, args)  # an unresolved configuration is refused
    f4.resolve_configs(args)
    cfg.write_text("ibrl_controller_node:\n  ros__parameters:\n    no_such_key: 1\n")
    planner.write_text("not: [a, planner, file\n")
    learner = f4.LEARNERS["prioritized_sweeping"](3, args)
    assert learner.core.cfg.learner.bandwidth == 0.2 and learner.core.cfg.seed == 3
    assert learner.core.cfg.mode == "learn" and learner.planner.cfg.budget_updates == 3
    json.loads(json.dumps(vars(args)))
    bad = f4.parse_args(["--config", str(cfg)])
    with pytest.raises(ValueError, match="no_such_key"):
        f4.resolve_configs(bad)  # a bad file fails in the parent, before any worker starts


def test_lane_planning_smoke_saves_each_run_and_prints_its_table(tmp_path):
    """bench/experiments/lane_planning.py: two budgets x one seed of two short trials; the runs'
    JSON is complete and --table reads it back."""
    script = ROOT / "bench" / "experiments" / "lane_planning.py"
    out = tmp_path / "lane.json"
    args = [
        sys.executable,
        str(script),
        "--seeds",
        "0",
        "--trials",
        "2",
        "--trial-time",
        "3",
        "--backups",
        "0",
        "50",
        "--workers",
        "1",
        "--eval-trials",
        "1",
        "--out",
        str(out),
    ]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    runs = json.loads(out.read_text())["runs"]
    assert sorted(r["backups"] for r in runs) == [0, 50]
    assert all(len(r["trials"]) == 2 and len(r["eval"]) == 1 for r in runs)
    planned = next(r for r in runs if r["backups"] == 50)
    assert planned["planner_updates"] > 0 and planned["q_max"] <= 0.0  # reward_max 0
    table = subprocess.run([sys.executable, str(script), "--table", str(out)],
                           capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert table.returncode == 0 and "| lane | 50 | 1 |" in table.stdout
