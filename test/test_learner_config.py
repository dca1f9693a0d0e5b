"""Learner config: defaults file, unknown keys, out-of-range values; schedules."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import pytest  # noqa: E402

from ibrl_controller.learner import ConfigError, LearnerConfig, Schedule  # noqa: E402


def test_yaml_defaults_match_dataclass():
    cfg = LearnerConfig.from_yaml(ROOT / "config" / "ibrl_learner.yaml")
    assert cfg == LearnerConfig()


def test_unknown_key_is_refused_by_name():
    with pytest.raises(ConfigError, match="tau_kk"):
        LearnerConfig.from_dict({"tau_kk": 1.0})


def test_unquoted_yaml_boolean_for_a_string_field_says_to_quote_it():
    import yaml

    value = yaml.safe_load("off")  # what `-p learner.sigma_mode=off` or an unquoted file gives
    with pytest.raises(ConfigError, match=r"sigma_mode=False: must be a string .*quote it"):
        LearnerConfig.from_dict({"sigma_mode": value})
    assert LearnerConfig.from_dict({"sigma_mode": yaml.safe_load('"off"')}).sigma_mode == "off"


@pytest.mark.parametrize(
    "key,value",
    [
        ("gamma", 1.0),
        ("tau_d", 5.0),
        ("k_neighbours", 0),
        ("alpha_initial", 0.0),
        ("size_bound_policy", "random"),
        ("bandwidth", -1.0),
        ("gamma", float("nan")),
        ("max_instances", 1.5),
        ("sigma_min_eig", 0.0),
        ("gamma", "0.9"),
    ],
)
def test_out_of_range_is_refused_by_name(key, value):
    with pytest.raises(ConfigError, match=key):
        LearnerConfig.from_dict({key: value})


def test_yaml_section_and_roundtrip(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("learner:\n  tau_k: 3.0\n  k_neighbours: 8\n")
    cfg = LearnerConfig.from_yaml(p, section="learner")
    assert cfg.tau_k == 3.0 and cfg.k_neighbours == 8
    assert LearnerConfig.from_dict(cfg.to_dict()) == cfg


def test_schedules():
    s = Schedule("exponential", 1.0, 0.1, 0.5, "step")
    assert s.value(0, 0) == 1.0
    assert s.value(2, 0) == pytest.approx(max(0.1, 2.718281828**-1.0))
    assert s.value(100, 0) == 0.1  # floor
    h = Schedule("harmonic", 0.5, 0.0, 1.0, "episode")
    assert h.value(1000, 3) == pytest.approx(0.5 / 4)
    assert Schedule("constant", 0.3, 0.0, 9.0, "step").value(10**6, 0) == 0.3
