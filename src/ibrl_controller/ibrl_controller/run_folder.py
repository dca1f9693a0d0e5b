"""A run folder: everything needed to understand and repeat a run.

runs/<name>/
  config.json        the resolved controller, learner and simulator configuration, the command
  versions.json      Python, numpy, scipy, this project's git commit
  trials.csv         one row per trial (summary + instances + wall time)
  summary.json       totals and the last trials' mean reward
  learning_curve.png reward per trial against trials
  learner.npz        the final learner checkpoint
"""

from __future__ import annotations

import csv
import dataclasses
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def make_run_dir(root: str | Path, name: str) -> Path:
    path = Path(root) / f"{time.strftime('%Y%m%d_%H%M%S')}_{name}"
    path.mkdir(parents=True, exist_ok=False)
    return path


def versions() -> dict:
    import scipy

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
        "git_commit": commit,
    }


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    return obj


def write_config(run_dir: Path, **parts) -> None:
    data = {k: _plain(v) for k, v in parts.items()}
    data["command"] = sys.argv
    (run_dir / "config.json").write_text(json.dumps(data, indent=2))
    (run_dir / "versions.json").write_text(json.dumps(versions(), indent=2))


TRIAL_COLUMNS = [
    "trial", "track", "dynamics", "target_speed", "total_reward", "duration", "steps",
    "termination_reason", "rms_lateral_error", "distance", "instances", "wall_time",
]  # fmt: skip


def write_trials(run_dir: Path, rows: list[dict]) -> None:
    with open(run_dir / "trials.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=TRIAL_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def write_summary(run_dir: Path, rows: list[dict], extra: dict | None = None) -> dict:
    rewards = np.array([r["total_reward"] for r in rows], dtype=float)
    last = rewards[-max(1, len(rewards) // 10) :]
    summary = {
        "trials": len(rows),
        "off_road": sum(r["termination_reason"] == "off_road" for r in rows),
        "mean_reward_last_10pct": float(last.mean()) if len(last) else float("nan"),
        "best_reward": float(rewards.max()) if len(rewards) else float("nan"),
        "steps": int(sum(r["steps"] for r in rows)),
        **(extra or {}),
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def plot_learning_curve(
    path: Path, rows: list[dict], reference: float | None = None, title: str = ""
) -> None:
    """Reward per trial against trials (raw points and a running mean; nothing cut)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rewards = np.array([r["total_reward"] for r in rows], dtype=float)
    trials = np.arange(1, len(rewards) + 1)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(trials, -rewards, ".", ms=3, alpha=0.5, label="IBRL, each trial")
    if len(rewards) >= 5:
        w = max(5, len(rewards) // 20)
        mean = np.convolve(rewards, np.ones(w) / w, mode="valid")
        ax.plot(trials[w - 1 :], -mean, "-", lw=2, label=f"IBRL, mean of {w}")
    if reference is not None:
        ax.axhline(-reference, color="k", ls="--", lw=1, label="hand-coded")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("cost per trial (−reward, log scale)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
