"""Bad `ibrl` invocations: exit status 2 and a reason naming the bad value or file, never a
traceback, and nothing written (no run folder)."""

from __future__ import annotations

import pytest

from ibrl_controller import cli


def invoke(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.fixture
def files(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"not a checkpoint")
    (tmp_path / "bad.yaml").write_text("a: [1,\n")
    (tmp_path / "badbag").mkdir()
    (tmp_path / "badbag" / "x.mcap").write_bytes(b"junk")
    return tmp_path


CASES = [  # argv (after the verb), words the reason must hold
    (["train", "--speeds", "-5"], ["--speeds", "-5"]),
    (["train", "--trials", "-3"], ["--trials", ">= 1"]),
    (["train", "--trials", "0"], ["--trials"]),
    (["train", "--trial-time", "nan"], ["--trial-time"]),
    (["train", "--tracks", "nowhere"], ["nowhere"]),
    (["train", "-p", "learner.gama=0.9"], ["gama"]),
    (["train", "--config", "{d}/missing.yaml"], ["missing.yaml"]),
    (["train", "--config", "{d}/bad.yaml"], ["bad.yaml"]),
    (["train", "--load", "{d}/bad.npz"], ["bad.npz"]),
    (["eval", "{d}/bad.npz"], ["bad.npz"]),
    (["eval", "{d}/missing.npz"], ["missing.npz"]),
    (["train", "-p", "features=[nope]"], ["nope"]),
    (["run", "--tracks", "nowhere"], ["nowhere"]),
    (["run", "--sim-config", "{d}/bad.yaml"], ["bad.yaml", "YAML"]),
    (["run", "--timeout", "-1"], ["--timeout"]),
    (["demo", "--speed", "nan"], ["--speed"]),
    (["bag", "info", "{d}/badbag"], ["x.mcap"]),
    (["bag", "recover", "{d}/badbag"], ["nothing could be recovered"]),
    (["rerun", "{d}/badbag"], ["badbag"]),
    (["rerun", "{d}/badbag", "--serve", "--web-port", "99999"], ["99999", "1-65535"]),
]


@pytest.mark.parametrize("argv,words", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_invocation_exits_2_with_its_reason(argv, words, files, capsys):
    runs = files / "runs"
    argv = [a.format(d=files) for a in argv]
    if argv[0] in ("train", "run", "demo"):
        argv += ["--runs-dir", str(runs)]
    rc, err = invoke(argv, capsys)
    assert rc == 2, err
    assert "Traceback" not in err
    for word in words:
        assert word in err, (word, err)
    assert not runs.exists() or not any(runs.iterdir())


@pytest.mark.ros
def test_a_failed_run_prints_the_nodes_own_reason(tmp_path, capsys):
    bad = tmp_path / "sim.yaml"
    bad.write_text("highway_sim_node:\n  ros__parameters:\n    dt: 0.0\n")
    argv = ["run", "--trials", "1", "--sim-config", str(bad), "--no-record",
            "--runs-dir", str(tmp_path / "runs")]  # fmt: skip
    rc, err = invoke(argv, capsys)
    assert rc == 1
    said = " ".join(err.split())  # the console wraps long lines
    assert "sim node exited (code 2)" in said and "dt must be a finite number" in said


def test_overrides_read_exponent_numbers_as_numbers():
    from ibrl_controller.stack_cli import parse_overrides

    got = parse_overrides(["learner.tie_tolerance=1e-4", "a=-2.5E3", "track=oval", "n=3"])
    assert got == {"learner.tie_tolerance": 1e-4, "a": -2500.0, "track": "oval", "n": 3}
