"""`ibrl train | eval | run | demo` end to end on tiny settings, in temporary folders: each
verb exits 0 and leaves a complete run folder (and, through ROS, a bag)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from ibrl_controller import cli
from ibrl_controller.learner import IBRLLearner

RUN_FILES = ("config.json", "versions.json", "trials.csv", "summary.json",
             "learning_curve.png", "learner.npz")  # fmt: skip


def only_run_dir(root: Path) -> Path:
    dirs = [p for p in root.iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def check_run_folder(run_dir: Path, trials: int) -> dict:
    for name in RUN_FILES:
        assert (run_dir / name).is_file() and (run_dir / name).stat().st_size > 0, name
    rows = list(csv.DictReader((run_dir / "trials.csv").read_text().splitlines()))
    assert len(rows) == trials
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["trials"] == trials and summary["steps"] == sum(int(r["steps"]) for r in rows)
    config = json.loads((run_dir / "config.json").read_text())
    assert "simulator" in config and "command" in config
    assert json.loads((run_dir / "versions.json").read_text())["numpy"]
    IBRLLearner.load(run_dir / "learner.npz")  # a valid checkpoint
    return config


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    runs = tmp_path_factory.mktemp("runs")
    assert cli.main(["train", "--trials", "2", "--trial-time", "2", "--runs-dir", str(runs)]) == 0
    return only_run_dir(runs)


def test_train(trained):
    config = check_run_folder(trained, 2)
    assert config["mode"] == "headless" and config["controller"]["mode"] == "learn"


def test_train_with_the_supervisor(tmp_path, capsys):
    args = ["train", "--trials", "2", "--trial-time", "3", "--runs-dir", str(tmp_path),
            "--supervisor", "-p", "supervisor.demonstration_trials=1"]  # fmt: skip
    assert cli.main(args) == 0
    assert "supervisor:" in capsys.readouterr().err
    import json

    summary = json.loads((only_run_dir(tmp_path) / "summary.json").read_text())
    assert summary["supervisor"]["fallback_steps"] >= 30  # the demonstration trial at least


def test_eval(trained, capsys):
    ckpt = str(trained / "learner.npz")
    args = ["eval", ckpt, "--tracks", "oval", "--speeds", "25", "--trials", "1",
            "--trial-time", "2"]  # fmt: skip
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "oval" in out and "hand-coded" in out


def test_bad_override_fails_before_anything_starts(tmp_path, capsys):
    args = ["run", "--trials", "1", "-p", "learner.gamma=2", "--runs-dir", str(tmp_path)]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "gamma" in err and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_bad_exported_domain_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("IBRL_CLAIMED_DOMAIN", raising=False)  # a user shell: nothing claimed
    monkeypatch.setenv("ROS_DOMAIN_ID", "seven")
    assert cli.main(["run", "--trials", "1", "--runs-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "ROS_DOMAIN_ID='seven'" in err and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())


@pytest.mark.ros
@pytest.mark.slow  # three ROS processes: ~20 s on a loaded 2-core machine
def test_run_through_ros(tmp_path):
    runs, bags = tmp_path / "runs", tmp_path / "bags"
    args = ["run", "--trials", "2", "--trial-time", "2", "--runs-dir", str(runs),
            "--bags-dir", str(bags), "--timeout", "120", "--supervisor"]  # fmt: skip
    assert cli.main(args) == 0
    run_dir = only_run_dir(runs)
    config = check_run_folder(run_dir, 2)
    assert config["mode"] == "ros" and config["controller"]["supervisor"]["enabled"]
    bag = bags / run_dir.name
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    # --supervisor: its decisions are in the bag, one per step, counted in the summary
    import json

    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["supervisor"]["steps"] > 0


@pytest.mark.ros
@pytest.mark.slow  # the stack, an evaluation and a Rerun conversion: ~25 s
def test_demo(tmp_path):
    pytest.importorskip("ibrl_controller.viz.convert", reason="the Rerun converter")
    runs, bags = tmp_path / "runs", tmp_path / "bags"
    args = ["demo", "--trials", "2", "--trial-time", "3", "--runs-dir", str(runs),
            "--bags-dir", str(bags)]  # fmt: skip
    assert cli.main(args) == 0
    run_dir = only_run_dir(runs)
    check_run_folder(run_dir, 2)
    assert (bags / run_dir.name / "metadata.yaml").is_file()
    assert (run_dir / "demo.rrd").stat().st_size > 0
    # the demo runs the whole design: the planner sweeps, its stats are in the bag and summary
    import json

    planning = json.loads((run_dir / "summary.json").read_text())["planner"]
    assert planning["strategy"] == "prioritized_sweeping" and planning["transitions"] > 0
