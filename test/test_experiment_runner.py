"""bench/experiments/runner.py on a real local Ray instance: a sweep killed part-way resumes to
the results of an uninterrupted one, a run killed mid-way continuing from its checkpoint bit for
bit; damaged, stale and failed runs are reported and run again while the others are kept; an
unreachable --address fails within seconds in one line."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import runner

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "bench" / "experiments"

# 2 learners x 2 seeds (+ the hand-coded runs on the same trials): 6 runs of about a second,
# each saving its state after every trial
TINY = ["--learners", "model_free", "prioritized_sweeping", "--seeds", "2", "--trials", "3",
        "--trial-time", "10", "--tracks", "oval", "--speeds", "25", "--eval-trials", "1",
        "--workers", "1", "--checkpoint-every", "1"]  # fmt: skip
TIMING = {"wall", "cpu"}  # measured, so different in every run


def _figure4(out: Path, *extra: str) -> list[str]:
    return [sys.executable, str(EXP / "figure4.py"), *TINY, "--out-dir", str(out), *extra]


def _untimed(value):
    """A run's result without its measured times."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _runs(out: Path) -> list[dict]:
    return _untimed(json.loads((out / "figure4_simple.json").read_text())["runs"])


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the script and everything it started (the embedded Ray's processes)."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    raise AssertionError("processes of the killed sweep are still running")


@pytest.mark.slow  # three sweeps of 6 short runs, each starting Ray: ~30 s
def test_sweep_killed_part_way_resumes_to_the_uninterrupted_results(tmp_path):
    """Killed once the first run is saved and another has a checkpoint: the saved run is
    kept, the checkpointed one continues, and every result (planner counters, instances,
    greedy evaluation) equals the uninterrupted sweep's exactly."""
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    proc = subprocess.run(_figure4(whole), capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]

    folder = cut / "figure4_simple_runs"
    killed = subprocess.Popen(_figure4(cut), cwd=ROOT, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if list(folder.glob("*.json")) and list(folder.glob("*.ckpt")):
                break
            time.sleep(0.02)
    finally:
        _kill_group(killed)
    saved = sorted(p.name for p in folder.glob("*.json"))
    assert 1 <= len(saved) < 6, saved  # killed after the first result, before the last
    assert list(folder.glob("*.ckpt"))  # and in the middle of a run
    (folder / ".model_free-seed1.99.tmp").write_text('{"format": "ibrl-run')  # a cut-off write

    proc = subprocess.run(_figure4(cut), capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert f"6 runs, {len(saved)} saved" in proc.stdout
    done = re.findall(r"^figure4: [^\s/]+ done\b", proc.stdout, re.M)  # not the live line
    assert len(done) == 6 - len(saved)  # only the unfinished ones ran
    assert "(started from its checkpoint)" in proc.stdout  # the killed run
    assert not list(folder.glob(".*.tmp")) and not list(folder.glob("*.ckpt"))
    assert _runs(cut) == _runs(whole)


def test_corrupt_stale_and_failed_runs_are_reported_and_run_again(tmp_path, capsys):
    """math.sqrt as the run: a worker imports it by name; sqrt(-1) raises in the worker."""
    opts = runner.SweepOptions(workers=1)
    first = [runner.Run("a", math.sqrt, (4.0,)), runner.Run("b", math.sqrt, (9.0,))]
    with runner.session(opts):
        assert runner.run_sweep("t", first, tmp_path, opts).values == [2.0, 3.0]
        (tmp_path / "b.json").write_text('{"format": "ibrl-run-result", "vers')  # damaged
        second = [runner.Run("a", math.sqrt, (16.0,)),  # other inputs: its file is stale
                  runner.Run("b", math.sqrt, (9.0,)),
                  runner.Run("c", math.sqrt, (-1.0,))]  # fmt: skip
        with pytest.raises(runner.SweepFailed, match="1 of 3 runs failed"):
            runner.run_sweep("t", second, tmp_path, opts)
        fresh = runner.SweepOptions(workers=1, fresh=True)  # starts over, in its own folder
        assert runner.run_sweep("t", first, tmp_path / "f", opts).reused == 0
        assert runner.run_sweep("t", first, tmp_path / "f", opts).reused == 2
        assert runner.run_sweep("t", first, tmp_path / "f", fresh).reused == 0
    out = capsys.readouterr().out
    assert "b.json is corrupt" in out and "a.json is stale" in out and "c FAILED" in out
    assert "math domain error" in (tmp_path / "c.failed.txt").read_text()
    assert (tmp_path / "b.json.corrupt").exists()  # kept for a look, never silently dropped
    for key, value in (("a", 4.0), ("b", 3.0)):  # the others finished and were saved
        saved, why = runner.load_result(tmp_path, key, second[0 if key == "a" else 1].fingerprint())
        assert why == "" and saved.value == value
    # everything saved: no Ray needed, the values come from the files
    again = runner.run_sweep("t", second[:2], tmp_path, opts)
    assert again.values == [4.0, 3.0] and again.reused == 2


def test_unreachable_address_fails_within_seconds_in_one_line(tmp_path):
    t0 = time.monotonic()
    proc = subprocess.run(_figure4(tmp_path, "--address", "127.0.0.1:1"), capture_output=True,
                          text=True, timeout=60, cwd=ROOT)  # fmt: skip
    assert time.monotonic() - t0 < 15
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("figure4.py: error: --address 127.0.0.1:1")


def test_a_port_that_is_not_a_ray_head_fails_by_the_deadline(monkeypatch):
    """Something listens but is not Ray: ray.init alone would retry for minutes."""
    monkeypatch.setattr(runner, "PROBE_TIMEOUT_S", 4.0)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    stop = threading.Event()

    def answer_garbage():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            conn.sendall(b"not ray\r\n")
            conn.close()

    thread = threading.Thread(target=answer_garbage, daemon=True)
    thread.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(runner.SweepError, match=f"127.0.0.1:{port}"):
            runner.check_address(f"127.0.0.1:{port}")
    finally:
        stop.set()
        thread.join()
        server.close()
    assert time.monotonic() - t0 < 8


class _Killed(Exception):
    pass


class _KilledAfterSave(runner.Checkpoint):
    """The process dies right after its first checkpoint is written."""

    def save(self, state) -> None:
        super().save(state)
        raise _Killed


@pytest.mark.parametrize("script", ["figure4", "lane_planning", "tracking", "forgetting", "peers"])
def test_a_run_continues_from_its_checkpoint_bit_for_bit(tmp_path, capsys, script):
    """In-process, without Ray: a run killed after its checkpoint of trial 2 and started again
    from it returns exactly what the uninterrupted run returns (learning curve, planner
    counters, instances, greedy evaluation, learned Sigma)."""
    if script == "figure4":
        import figure4 as f4

        args = f4.resolve_configs(f4.parse_args(
            ["--trials", "4", "--trial-time", "10", "--tracks", "oval", "winding", "--speeds",
             "25", "--eval-trials", "1"]))  # fmt: skip
        run = lambda **kw: f4.run_one("prioritized_sweeping", 0, args, **kw)  # noqa: E731
    elif script == "lane_planning":
        import lane_planning as lp

        args = lp.resolve_configs(lp.parse_args(
            ["--trials", "4", "--trial-time", "5", "--eval-trials", "1"]))  # fmt: skip
        run = lambda **kw: lp.one_run(1, 50, args, **kw)  # noqa: E731
    elif script == "tracking":
        import tracking

        args = tracking.parse_args(["--smoke", "--trials", "4"])
        tracking.resolve_configs(args)
        run = lambda **kw: tracking.run_job("prioritized_sweeping", 0, args, **kw)  # noqa: E731
    elif script == "forgetting":  # both phases, 4 trials of IBRL, evaluations between them
        import forgetting

        args = forgetting.f4.resolve_configs(forgetting.parse_args(["--smoke"]))
        run = lambda **kw: forgetting.run_one("ibrl", 0, args, **kw)  # noqa: E731
    else:
        import peers

        argv = ["--part", "learners", "--smoke", "--learners", "ibrl"]
        args = peers.learner_args(peers.f4.resolve_configs(peers.parse_args(argv)))
        run = lambda **kw: peers.learner_job("ibrl", 0, args, **kw)  # noqa: E731
    whole = run()
    path = str(tmp_path / "run.ckpt")
    with pytest.raises(_Killed):
        run(checkpoint=_KilledAfterSave(path, 2))
    capsys.readouterr()
    continued = run(checkpoint=runner.Checkpoint(path, 2))
    assert f"continuing from {path} after trial 2" in capsys.readouterr().out
    timing = TIMING | {"train_cpu"}
    strip = lambda v: {k: v[k] for k in v if k not in timing}  # noqa: E731
    assert strip(_untimed(continued)) == strip(_untimed(whole))
    if script == "lane_planning":  # the planner's state (DBN, queue, its rng) is in play
        assert whole["planner_updates"] > 0


def test_the_fingerprint_covers_what_a_run_computes_not_where_or_which_runs():
    import figure4 as f4

    def fingerprint(*argv: str) -> str:
        args = f4.resolve_configs(f4.parse_args(["--trials", "3", *argv]))
        return runner.Run("model_free-seed0", f4.run_one, ("model_free", 0, args), 1,
                          f4.SELECTORS).fingerprint()  # fmt: skip

    base = fingerprint()
    assert fingerprint("--seeds", "7", "--learners", "model_free", "dyna") == base
    assert fingerprint("--workers", "5", "--address", "h:1", "--fresh", "--out-dir", "x") == base
    assert fingerprint("--checkpoint-every", "3") == base
    assert fingerprint("--trials", "4") != base  # argparse: the last --trials wins
    assert fingerprint("-p", "learner.bandwidth=0.2") != base
    assert fingerprint("--eval-trials", "3") != base
