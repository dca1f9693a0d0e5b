"""The hill-climbing tuner improves poor gains and writes a loadable gains file."""

from highway_sim.handcoded import HandcodedGains, load_handcoded_gains
from highway_sim.tune import evaluate, hill_climb, main


def test_hill_climb_improves_a_sluggish_controller():
    poor = HandcodedGains(k_lateral=0.004, k_heading=0.1, preview_time=0.5)
    lines = []

    def score(g):
        return evaluate(g, ["oval"], [25.0], seeds=[0], trial_time=15.0)

    best, ev = hill_climb(poor, score, rounds=2, step=0.5, log=lines.append)
    assert ev.objective > score(poor).objective
    assert best.k_lateral > poor.k_lateral  # a 0.5 m initial offset wants a stiffer loop
    assert len(lines) == 3 and "objective" in lines[-1]


def test_cli_writes_gains_yaml(tmp_path, capsys):
    out = tmp_path / "gains.yaml"
    argv = ["--track", "oval", "--speed", "25", "--trial-time", "5", "--rounds", "1",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "best gains" in printed and "wrote" in printed
    gains = load_handcoded_gains(out)
    assert isinstance(gains, HandcodedGains)
    assert "tuned by: python -m highway_sim.tune --track oval" in out.read_text()
