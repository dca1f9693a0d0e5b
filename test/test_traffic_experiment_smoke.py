"""bench/experiments/tracking.py --smoke: training of both IBRL variants, the PD and IDM
baselines on the same trials, greedy evaluation, plot, table and raw data (docs/traffic.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "experiments" / "tracking.py"


def test_tracking_smoke_writes_plot_table_and_data(tmp_path):
    proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke", "--out-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=180, cwd=ROOT)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    png, md, raw = (tmp_path / f"tracking_learning.{ext}" for ext in ("png", "md", "json"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rows = [line for line in md.read_text().splitlines() if line.startswith("| ")][1:]
    cells = {tuple(c.strip() for c in r.strip("|").split("|")[:2]) for r in rows}
    scenarios = ("steady", "sinusoidal", "braking")
    controllers = ("IBRL model-free", "IBRL + prioritized sweeping", "PD (hill-climbed gains)",
                   "IDM as controller")  # fmt: skip
    assert cells == {(s, c) for s in scenarios for c in controllers}
    data = json.loads(raw.read_text())
    kinds = {r["kind"]: r for r in data["results"]}
    assert set(kinds) == {"model_free", "prioritized_sweeping", "pd", "idm"}
    for r in kinds.values():
        assert [t["scenario"] for t in r["trials"]] == list(scenarios) * 2
        assert all(t["reason"] in ("timeout", "collision", "lost_lead") for t in r["trials"])
    assert kinds["model_free"]["instances"] > 0
    # PD and IDM drove the same trials (same simulator seeds): PD, tuned, completes them all
    assert all(t["reason"] == "timeout" for t in kinds["pd"]["trials"])
