"""Bag -> .rrd conversion: entities, counts and values read back with the SDK's RrdReader,
`rerun rrd verify`, partial bags, the `ibrl rerun` verb and the localhost-only web server."""

from __future__ import annotations

import shutil
import subprocess
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from ibrl_controller.viz import drive
from ibrl_controller.viz.bagio import DEFAULT_TOPICS, FIELDS, BagReadError, read_bag
from ibrl_controller.viz.convert import convert_bag
from ibrl_controller.viz.live import rerun_executable, start_web_server
from ibrl_controller.viz.rrdread import read_rrd
from synthetic_drive import synthesize_drive, write_bag

SCALARS = "Scalars:scalars"


pytestmark = pytest.mark.usefixtures("rerun_home")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 3-trial synthetic drive (the first ends off road), its bag and its recording."""
    tmp = tmp_path_factory.mktemp("viz_convert")
    data = synthesize_drive(n_trials=3, steps_per_trial=120, seed=2)
    counts = write_bag(tmp / "bag", data)
    report = convert_bag(tmp / "bag", tmp / "run.rrd")
    return data, counts, report, read_rrd(tmp / "run.rrd")


def scalars(entity) -> np.ndarray:
    values = entity.columns[SCALARS]
    assert all(len(v) == 1 for v in values)
    return np.array([v[0] for v in values])


def test_all_expected_entities_are_written(run):
    _, _, report, rrd = run
    expected = {
        drive.ROAD_CENTRE,
        drive.ROAD_EDGES,
        drive.VEHICLE,
        drive.TRAIL,
        drive.TRIAL_PATH,
        drive.TRIAL_LOG,
        "plots/lateral_offset",
        "plots/heading_error",
        "plots/steering/actual",
        "plots/steering/command",
        "plots/speed/actual",
        "plots/speed/target",
        "plots/reward",
        "trials/total_reward",
        "trials/success",
        "learner/instances",
        "learner/td_error",
        "learner/epsilon",
        "learner/step_time_ms",
        "planner/updates",
        "planner/queue_length",
        "planner/model_error",
        "planner/budget_used",
    }
    assert expected <= set(rrd)
    assert expected <= set(report.entities)
    assert report.missing == [] and report.skipped == []
    for name in expected:
        assert rrd[name].rows > 0, name
        assert drive.SIM_TIME in rrd[name].timelines, name


def test_per_step_plots_equal_the_bag_messages(run):
    data, counts, _, rrd = run
    s = data.step
    lateral = rrd["plots/lateral_offset"]
    assert lateral.rows == counts["/lane/geometry"] == len(s["sim_time"])
    np.testing.assert_array_equal(scalars(lateral), s["lateral_offset"])
    np.testing.assert_allclose(lateral.times("sim_time"), s["sim_time"], atol=1e-9)
    np.testing.assert_array_equal(lateral.times("trial"), s["trial"])
    np.testing.assert_array_equal(scalars(rrd["plots/heading_error"]), s["heading_error"])
    np.testing.assert_array_equal(scalars(rrd["plots/steering/actual"]), s["steering_angle"])
    np.testing.assert_array_equal(scalars(rrd["plots/steering/command"]), s["steering_command"])
    np.testing.assert_array_equal(scalars(rrd["plots/speed/actual"]), s["speed"])
    reward = rrd["plots/reward"]
    assert reward.rows == counts["/sim/reward"] == int(np.sum(s["step"] > 0))
    np.testing.assert_array_equal(scalars(reward), s["reward"][s["step"] > 0])


def test_vehicle_pose_is_an_arrow_along_the_heading(run):
    data, _, _, rrd = run
    s = data.step
    vehicle = rrd[drive.VEHICLE]
    assert vehicle.rows == len(s["x"])
    origins = np.array([o[0] for o in vehicle.columns["Arrows2D:origins"]])
    vectors = np.array([v[0] for v in vehicle.columns["Arrows2D:vectors"]])
    np.testing.assert_allclose(origins, np.c_[s["x"], s["y"]], rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(np.arctan2(vectors[:, 1], vectors[:, 0]), s["heading"], atol=1e-5)
    np.testing.assert_allclose(np.hypot(*vectors.T), drive.DriveStyle().arrow_length, rtol=1e-5)


def test_road_strips_follow_the_road_message(run):
    data, _, _, rrd = run
    centre = np.array(rrd[drive.ROAD_CENTRE].columns["LineStrips2D:strips"][0][0])
    road = data.road
    assert len(centre) == len(road.centre) + 1  # closed loop repeats the first point
    np.testing.assert_allclose(centre[:-1], road.centre, atol=1e-4)
    edges = rrd[drive.ROAD_EDGES].columns["LineStrips2D:strips"][0]
    np.testing.assert_allclose(np.array(edges[0])[:-1], road.left, atol=1e-4)
    np.testing.assert_allclose(np.array(edges[1])[:-1], road.right, atol=1e-4)


def test_trail_grows_per_trial_and_each_trial_gets_its_path(run):
    data, _, _, rrd = run
    every = drive.DriveStyle().trail_every
    steps = data.trial["steps"]
    trail = rrd[drive.TRAIL]
    assert trail.rows == int(np.sum(steps // every))
    lengths = [len(row[0]) for row in trail.columns["LineStrips2D:strips"]]
    first_trial = trail.times("trial") == 0
    # within a trial the path so far grows by `every` points per row (below the thinning limit)
    assert lengths[: int(np.sum(first_trial))] == [every * (i + 1) for i in range(sum(first_trial))]
    paths = rrd[drive.TRIAL_PATH]
    assert paths.rows == len(steps)
    np.testing.assert_array_equal(paths.times("trial"), data.trial["trial"])
    assert [len(row[0]) for row in paths.columns["LineStrips2D:strips"]] == list(steps)


def test_trial_results_on_the_trial_timeline(run):
    data, counts, _, rrd = run
    total = rrd["trials/total_reward"]
    assert total.rows == counts["/sim/trial_result"] == len(data.trial["trial"])
    np.testing.assert_allclose(scalars(total), data.trial["total_reward"])
    np.testing.assert_array_equal(total.times("trial"), data.trial["trial"])
    reasons = [str(r) for r in data.trial["termination_reason"]]
    assert "off_road" in reasons and "timeout" in reasons
    np.testing.assert_array_equal(scalars(rrd["trials/success"]), [r == "timeout" for r in reasons])
    log = rrd[drive.TRIAL_LOG]
    levels = [row[0] for row in log.columns["TextLog:level"]]
    assert levels == ["WARN" if r == "off_road" else "INFO" for r in reasons]
    texts = [row[0] for row in log.columns["TextLog:text"]]
    assert all(f"trial {k} ended: {r}" in t for k, r, t in zip(range(3), reasons, texts))


def test_learner_and_planner_statistics(run):
    data, counts, _, rrd = run
    ls, ps = data.learner, data.planner
    assert rrd["learner/instances"].rows == counts["/ibrl/stats"] == len(ls["sim_time"])
    np.testing.assert_array_equal(scalars(rrd["learner/instances"]), ls["instance_count"])
    np.testing.assert_allclose(scalars(rrd["learner/td_error"]), ls["td_error"])
    np.testing.assert_allclose(scalars(rrd["learner/epsilon"]), ls["epsilon"])
    np.testing.assert_allclose(scalars(rrd["learner/step_time_ms"]), 1e3 * ls["step_time"])
    assert rrd["planner/updates"].rows == counts["/ibrl/planner/stats"]
    np.testing.assert_array_equal(scalars(rrd["planner/queue_length"]), ps["queue_length"])
    np.testing.assert_allclose(scalars(rrd["planner/model_error"]), ps["model_error"])
    np.testing.assert_allclose(scalars(rrd["planner/budget_used"]), ps["budget_used"])


def test_rerun_rrd_verify_accepts_the_recording(run):
    _, _, report, _ = run
    result = subprocess.run(
        [rerun_executable(), "rrd", "verify", str(report.output)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr


def test_bag_missing_topics_converts_what_is_there(tmp_path):
    data = synthesize_drive(n_trials=1, steps_per_trial=40, seed=2)
    write_bag(tmp_path / "bag", data, topics=["/vehicle/state", "/lane/geometry"])
    report = convert_bag(tmp_path / "bag", tmp_path / "part.rrd")
    assert set(report.missing) == set(DEFAULT_TOPICS) - {"/vehicle/state", "/lane/geometry"}
    assert any("/sim/road" in note and "road" in note for note in report.notes())
    rrd = read_rrd(tmp_path / "part.rrd")
    assert rrd["plots/lateral_offset"].rows == 40
    assert rrd[drive.VEHICLE].rows == 40
    assert drive.ROAD_CENTRE not in rrd and "plots/reward" not in rrd
    assert not any(name.startswith(("learner/", "planner/")) and rrd[name].rows for name in rrd)


def test_cli_converts_notes_missing_topics_and_skips_open_without_display(
    tmp_path, capsys, monkeypatch
):
    from ibrl_controller.cli import main

    data = synthesize_drive(n_trials=1, steps_per_trial=30, seed=3)
    write_bag(tmp_path / "bag", data, topics=["/vehicle/state", "/sim/road"])
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["rerun", str(tmp_path / "bag"), "--open"]) == 0
    out, err = capsys.readouterr()
    assert (tmp_path / "bag.rrd").is_file() and "wrote" in out
    assert "note: bag has no /lane/geometry" in err and "no display" in err
    assert read_rrd(tmp_path / "bag.rrd")[drive.VEHICLE].rows == 30
    assert main(["rerun", str(tmp_path / "nothing")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["rerun", str(tmp_path / "empty"), "-o", str(tmp_path / "x.rrd")]) == 2
    assert "cannot open bag" in capsys.readouterr().err


def _rosbags_columns(bag: Path) -> dict[str, dict[str, list]]:
    """The bag read by rosbags (an independent reader and CDR decoder), types from the bag's
    embedded definitions: topic -> field -> values, in the bag's order."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    out: dict[str, dict[str, list]] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            if conn.msgtype not in store.fielddefs:
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            cols = out.setdefault(conn.topic, {})
            for name in FIELDS.get(conn.msgtype, ()):
                cols.setdefault(name, []).append(getattr(msg, name))
    return out


def test_the_reader_agrees_with_rosbags(run, tmp_path):
    """read_bag (the project's MCAP reader) and rosbags decode the same bag to the same columns;
    types come from the bag's embedded definitions, so no installed ibrl_msgs is needed."""
    data, counts, report, _ = run
    bag = Path(report.output).parent / "bag"
    cols = read_bag(bag)
    assert cols.counts == counts
    np.testing.assert_array_equal(
        cols.topics["/lane/geometry"]["lateral_offset"], data.step["lateral_offset"]
    )
    reference = _rosbags_columns(bag)
    assert set(reference) == set(cols.topics)
    compared = 0
    for topic, fields in reference.items():
        for name, values in fields.items():
            ours = cols.topics[topic][name]
            for a, b in zip(ours, values, strict=True):  # stamps rise in bag order here
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b), f"{topic}.{name}")
            compared += 1
    assert compared > 30
    with pytest.raises(BagReadError, match="cannot open bag"):
        read_bag(tmp_path / "no_such_bag")
    with pytest.raises(ValueError, match="no column layout"):
        read_bag(bag, topics={"/x": "std_msgs/msg/String"})


def _listen_addresses(port: int) -> set[str]:
    """Local IPv4 addresses listening on `port`, from /proc/net/tcp (state 0A = LISTEN)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if state == "0A" and int(p, 16) == port:
            found.add(".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_web_viewer_serves_on_localhost_only(run):
    _, _, report, _ = run
    proc, url, proxy = start_web_server(rrd=report.output)
    try:
        assert url.startswith("http://127.0.0.1:") and "127.0.0.1" in proxy
        web_port = int(url.split(":")[2].split("/")[0])
        grpc_port = int(proxy.split(":")[2].split("/")[0])
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        assert _listen_addresses(web_port) == {"127.0.0.1"}
        assert _listen_addresses(grpc_port) == {"127.0.0.1"}
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    # the process we hold is the server itself (no wrapper left running it as an orphan)
    assert _listen_addresses(web_port) == set() and _listen_addresses(grpc_port) == set()


def test_convert_rejects_a_non_rrd_output(run, tmp_path):
    _, _, report, _ = run
    with pytest.raises(ValueError, match=r"\.rrd"):
        convert_bag(report.output.parent / "bag", tmp_path / "out.mcap")
    assert shutil.which("rerun") or rerun_executable()
