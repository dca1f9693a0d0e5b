"""bench/experiments/figure4.py --smoke: the whole pipeline (parallel seeds, hand-coded
reference, greedy evaluation, table, plot, raw data) runs and writes parseable outputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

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
