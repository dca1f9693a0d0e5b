"""Figure 4 of Forbes & Andre (Section 3): lane following with the simple dynamics, learned
controllers against the hand-coded (feed-forward + PD) one, reward per trial against trials.

Each seed trains a fresh controller from scratch on a schedule that cycles the evaluation
tracks x speeds (tracks vary fastest), with the controller configuration of
config/ibrl_controller.yaml (+ `-p name=value` overrides). The hand-coded controller drives the
very same trials (same simulator seed, so the same start offsets), which gives a per-trial
reference. After training, the greedy policy is evaluated on every track x speed (fixed seeds,
both controllers on the same trials).

Outputs (in --out-dir, default docs/img):
  figure4_simple.png   reward per trial (as a cost, log axis) against trials: mean over seeds
                       and a 95 % t-band, per learner, with the hand-coded curve; no smoothing
  figure4_simple.md    table: final greedy reward per track/speed, ratio to hand-coded,
                       trials to reach 1.5x and 3x the hand-coded cost
  figure4_simple.json  every trial of every run (the raw data behind both)
  figure4_simple_runs/ one result file per run, written as it finishes: the same command
                       again resumes (finished runs kept; --fresh starts over)

    .venv/bin/python bench/experiments/figure4.py                 # model-free, 3 seeds x 120 trials
    .venv/bin/python bench/experiments/figure4.py --learners model_free prioritized_sweeping
    .venv/bin/python bench/experiments/figure4.py --smoke         # < 1 min
    .venv/bin/python bench/experiments/figure4.py --seeds 2 --trials 60 -p steering_range=0.05
    .venv/bin/python bench/experiments/figure4.py --address HEAD:6379   # on a Ray cluster

Learners are built by a factory (LEARNERS: name -> (seed, args) -> Learner): `model_free` is
the controller core alone; `prioritized_sweeping`, `dyna`, `forward`, `backward` wrap the same
core in ibrl_controller.planning.PlanningController with config/planner.yaml (`-P name=value`
overrides), the planner working on the core's own learner between control steps. Every trial
records the worker's CPU time, so the cost of planning per trial is measured in the same run.
Runs are Ray tasks (runner.py: embedded Ray with --workers CPUs, or --address a cluster).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for _pkg in ("ibrl_controller", "highway_sim"):
    if str(ROOT / "src" / _pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / "src" / _pkg))

import numpy as np  # noqa: E402
import runner  # noqa: E402

TRACKS = ("figure_eight", "oval", "winding")
SPEEDS = (15.0, 25.0, 35.0)
THRESHOLDS = (1.5, 3.0)
EVAL_SEED = 1000
CHATTER_SKIP = 100  # [steps] the first 10 s of an evaluation trial correct its start offset
# options that only choose the sweep's runs
SELECTORS = frozenset({"seeds", "first_seed", "learners"})


# ---- learners: a factory per curve ---------------------------------------------------------
@dataclass
class Learner:
    """What a curve needs: `agent` drives training trials (begin_trial/step, learning on);
    `core` is the ControllerCore whose greedy policy is evaluated; `count` its instances."""

    agent: object
    core: object
    planner: object = None  # ibrl_controller.planning.Planner, for the planning strategies

    def count(self) -> int:
        return int(self.core.learner.q.count)

    def stats(self) -> dict:
        """The planner's counters at the end of training (empty for model-free)."""
        if self.planner is None:
            return {}
        s = self.planner.stats
        return dict(updates=int(s.updates), skipped=int(s.skipped),
                    model_error=float(s.model_error))  # fmt: skip


def resolve_configs(args: argparse.Namespace) -> argparse.Namespace:
    """Read the parameter files once, in the parent process, into plain dicts on ``args``
    (controller_params, planner_params): the workers build their configurations from them, so
    a file edited during a long run cannot reach a run in progress (workers that load it late
    would fail on keys their code does not know), and the results' JSON records the exact
    parameters."""
    from ibrl_controller.controller import controller_config_from_params, load_controller_params
    from ibrl_controller.planning import PlannerConfig

    args.controller_params = load_controller_params(args.config, parse_overrides(args.param))
    controller_config_from_params(dict(args.controller_params))  # bad parameters fail here
    if getattr(args, "planner_config", None):
        overrides = parse_overrides(getattr(args, "planner_param", []))
        args.planner_params = PlannerConfig.yaml_params(args.planner_config, overrides)
        PlannerConfig.from_dict(dict(args.planner_params))
    return args


def _core(seed: int, args: argparse.Namespace):
    from ibrl_controller.controller import ControllerCore, controller_config_from_params

    if getattr(args, "controller_params", None) is None:
        raise RuntimeError("figure4.resolve_configs(args) must run in the parent process first")
    return ControllerCore(
        controller_config_from_params({**args.controller_params, "seed": seed, "mode": "learn"})
    )


def model_free(seed: int, args: argparse.Namespace) -> Learner:
    """Model-free IBRL (Section 1): the controller core, from scratch."""
    core = _core(seed, args)
    return Learner(core, core)


def planning(strategy: str) -> Callable[[int, argparse.Namespace], Learner]:
    """Model-based IBRL (Section 2, Figure 2): the same controller core from scratch, plus a
    planner (config/planner.yaml + `-P` overrides, strategy and seed replaced) that learns the
    DBN model and runs its value-propagation budget after every control step, on the core's
    own learner (PlanningController, the order the ROS nodes run in)."""

    def build(seed: int, args: argparse.Namespace) -> Learner:
        from ibrl_controller.planning import PlannerConfig, PlanningController

        params = {**args.planner_params, "strategy": strategy, "seed": seed}
        ctl = PlanningController.build(_core(seed, args), PlannerConfig.from_dict(params))
        return Learner(ctl, ctl.core, ctl.planner)

    return build


def parse_overrides(items: list[str]) -> dict:
    """`-p NAME=VALUE` items as a dict (the `ibrl` CLI's parser: values as YAML, 1e-4 a number)."""
    from ibrl_controller.stack_cli import parse_overrides as parse

    return parse(items)


PLANNING = ("prioritized_sweeping", "dyna", "forward", "backward")
LEARNERS: dict[str, Callable[[int, argparse.Namespace], Learner]] = {
    "model_free": model_free,
    **{name: planning(name) for name in PLANNING},
}
LABELS = {
    "model_free": "model-free IBRL",
    "prioritized_sweeping": "IBRL + prioritized sweeping",
    "dyna": "IBRL + Dyna",
    "forward": "IBRL + forward search",
    "backward": "IBRL + backward search",
    "handcoded": "hand-coded (feed-forward + PD)",
}


# ---- one run -------------------------------------------------------------------------------
def _sim(args, track: str, speed: float, seed: int):
    from highway_sim.simulator import SimConfig, Simulator

    cfg = SimConfig(
        track=track, speed=speed, dynamics=args.dynamics, max_trial_time=args.trial_time
    )
    return Simulator(cfg, seed=seed)


@dataclass
class Training:
    """A training run between two trials: everything its next trial depends on (learner,
    planner, their random generators, the simulator's), so a checkpoint of it continues the
    run bit for bit. `wall` adds up the training trials' wall time over every continuation."""

    learner: Learner
    sim: object
    rows: list[dict] = field(default_factory=list)
    wall: float = 0.0


def train(args, seed: int, build: Callable[[], Learner], checkpoint=None) -> Training:
    """args.trials training trials on the schedule (tracks fastest), the learner from `build`,
    or from `checkpoint` (runner.Checkpoint) when it holds a saved state; the state is saved
    there every checkpoint.every trials."""
    from highway_sim.schedule import TrialSchedule
    from ibrl_controller.training import run_trial

    state = checkpoint.load() if checkpoint is not None else None
    if state is None:
        state = Training(build(), _sim(args, args.tracks[0], args.speeds[0], seed))
    else:
        print(f"continuing from {checkpoint.path} after trial {len(state.rows)}", flush=True)
    schedule = TrialSchedule.of(args.tracks, args.speeds)
    while len(state.rows) < args.trials:
        i = len(state.rows)
        track, speed = schedule.trial(i)
        cpu, wall = time.process_time(), time.perf_counter()  # this worker process only
        s = run_trial(state.sim, state.learner.agent, track, speed)
        state.wall += time.perf_counter() - wall
        state.rows.append(
            dict(
                trial=i + 1,
                track=track,
                speed=speed,
                reward=s.total_reward,
                off_road=s.termination_reason == "off_road",
                steps=s.steps,
                cpu=time.process_time() - cpu,
                **_supervision(state.learner),
            )
        )
        if checkpoint is not None and checkpoint.due(i + 1) and i + 1 < args.trials:
            checkpoint.save(state)
    return state


def _supervision(learner: Learner) -> dict:
    """The safety supervisor's take-overs and the steps its fallback drove in the trial just
    run (nothing when the learner has no supervisor)."""
    sup = getattr(learner.core, "supervisor", None)
    if sup is None:
        return {}
    return dict(interventions=sup.trial_interventions, supervised_steps=sup.trial_steps)


def evaluate_trials(args, agent, cells) -> dict[str, list[dict]]:
    """args.eval_trials fixed-seed trials per cell (the same start offsets for every agent and
    seed): reward and whether it left the road, per trial. The agent is not changed here; a
    learner must be in evaluate mode (greedy, no learning)."""
    from ibrl_controller.training import run_trial, steering_chatter

    out = {}
    for track, speed in cells:
        sim = _sim(args, track, speed, EVAL_SEED)
        rows = []
        for _ in range(args.eval_trials):
            steering: list[float] = []
            s = run_trial(sim, agent, track, speed, steering)
            rows.append(dict(reward=s.total_reward, off_road=s.termination_reason == "off_road",
                             chatter=steering_chatter(steering[CHATTER_SKIP:])))  # fmt: skip
        out[f"{track}@{speed:g}"] = rows
    return out


def _supervised_share(runs: list[dict]) -> dict[str, list[float]]:
    """Per seed, the percentage of training steps the supervisor's fallback drove, over all
    trials and after trial 100; empty when the runs recorded no supervisor."""
    if not runs or "supervised_steps" not in runs[0]["trials"][0]:
        return {}

    def share(rows):
        steps = sum(t["steps"] for t in rows)
        return round(100.0 * sum(t["supervised_steps"] for t in rows) / max(steps, 1), 3)

    return dict(
        all=[share(r["trials"]) for r in runs],
        after_100=[share(r["trials"][100:]) for r in runs],
    )


def evaluate_greedy(args, agent, cells) -> tuple[dict[str, float], float]:
    """Mean reward per cell over args.eval_trials fixed-seed trials, no learning, and the
    steering chatter [rad] over all of them."""
    trials = evaluate_trials(args, agent, cells)
    chatter = float(np.mean([t["chatter"] for ts in trials.values() for t in ts]))
    return {key: float(np.mean([t["reward"] for t in ts])) for key, ts in trials.items()}, chatter


def _handcoded():
    from highway_sim.handcoded import HandcodedController

    return HandcodedController()


def run_one(name: str, seed: int, args: argparse.Namespace, checkpoint=None) -> dict:
    """Train learner `name` with `seed` (continuing from `checkpoint`'s state when it has one);
    the hand-coded controller on the same trials."""
    if name == "handcoded":
        run = train(args, seed, lambda: Learner(_handcoded(), None), checkpoint)
        return dict(name=name, seed=seed, trials=run.rows, wall=run.wall)
    run = train(args, seed, lambda: LEARNERS[name](seed, args), checkpoint)
    learner, rows, wall = run.learner, run.rows, run.wall
    cfg = learner.core.cfg
    cfg.mode = "evaluate"  # greedy policy, no learning, no memory change
    final, chatter = evaluate_greedy(args, learner.core, _cells(args))
    return dict(
        name=name,
        seed=seed,
        trials=rows,
        final=final,
        chatter=chatter,
        wall=wall,
        instances=learner.count(),
        planner=learner.stats(),
    )


def seed_range(args) -> range:
    return range(args.first_seed, args.first_seed + args.seeds)


def _cells(args) -> list[tuple[str, float]]:
    return [(t, float(v)) for v in args.speeds for t in args.tracks]


# ---- analysis ------------------------------------------------------------------------------
def trials_to(ratio: np.ndarray, threshold: float) -> float:
    """1-based index of the first trial with cost ratio <= threshold (nan: not reached)."""
    hit = np.flatnonzero(ratio <= threshold)
    return float(hit[0] + 1) if len(hit) else math.nan


def cycle_ratio(cost: np.ndarray, ref: np.ndarray, window: int) -> np.ndarray:
    """Cost over the last `window` trials (one schedule cycle) / the hand-coded cost over the
    same trials; nan until a full window exists. This is an honest running ratio: the same
    trials for both controllers, no smoothing beyond one cycle of the schedule."""
    out = np.full(len(cost), np.nan)
    for i in range(window - 1, len(cost)):
        out[i] = cost[i - window + 1 : i + 1].sum() / ref[i - window + 1 : i + 1].sum()
    return out


def _fmt(x: float, nd: int = 0) -> str:
    return "not reached" if not math.isfinite(x) else f"{x:.{nd}f}"


def _reached(values: list[float]) -> str:
    ok = [v for v in values if math.isfinite(v)]
    if not ok:
        return "not reached"
    mean = f"{np.mean(ok):.0f}"
    return mean if len(ok) == len(values) else f"{mean} ({len(ok)}/{len(values)} seeds)"


def analyse(results: list[dict], args) -> tuple[str, dict]:
    """The markdown table and a summary dict."""
    cells = _cells(args)
    ref_by_seed = {r["seed"]: r for r in results if r["name"] == "handcoded"}
    hc_final, hc_chatter = evaluate_greedy(args, _handcoded(), cells)
    lines, summary = [], {"handcoded_final": hc_final, "handcoded_chatter": hc_chatter,
                          "learners": {}}  # fmt: skip
    for name in [n for n in args.learners]:
        runs = sorted((r for r in results if r["name"] == name), key=lambda r: r["seed"])
        lines += [
            f"**{LABELS.get(name, name)}**: {len(runs)} seeds x {args.trials} trials of "
            f"{args.trial_time:g} s (schedule cycling {len(cells)} track/speed cells); final = "
            f"greedy policy after training, {args.eval_trials} fixed-seed trial(s) per cell, "
            "mean over seeds (min-max in brackets).",
            "",
            "| track | speed [m/s] | final reward | hand-coded | ratio (cost) | "
            "trials to 1.5x | trials to 3x |",
            "|---|---|---|---|---|---|---|",
        ]
        info = {"cells": {}}
        for track, speed in cells:
            key = f"{track}@{speed:g}"
            finals = np.array([r["final"][key] for r in runs])
            hc = hc_final[key]
            ttt = {thr: [] for thr in THRESHOLDS}
            for r in runs:
                ref = ref_by_seed[r["seed"]]["trials"]
                idx = [
                    i
                    for i, t in enumerate(r["trials"])
                    if (t["track"], t["speed"]) == (track, speed)
                ]
                ratio = np.array([r["trials"][i]["reward"] / ref[i]["reward"] for i in idx])
                for thr in THRESHOLDS:
                    k = trials_to(ratio, thr)
                    ttt[thr].append(float(idx[int(k) - 1] + 1) if math.isfinite(k) else math.nan)
            ratio = finals.mean() / hc
            lines.append(
                f"| {track} | {speed:g} | {finals.mean():.4f} [{finals.min():.4f}, "
                f"{finals.max():.4f}] | {hc:.4f} | {ratio:.2f} | {_reached(ttt[1.5])} | "
                f"{_reached(ttt[3.0])} |"
            )
            info["cells"][key] = dict(
                final=finals.tolist(),
                handcoded=hc,
                ratio=ratio,
                trials_to={str(k): v for k, v in ttt.items()},
            )
        all_final = np.mean([np.mean(list(r["final"].values())) for r in runs])
        hc_all = float(np.mean(list(hc_final.values())))
        seed_ratio = [float(np.mean(list(r["final"].values())) / hc_all) for r in runs]
        chatter = [r.get("chatter", math.nan) * 1e3 for r in runs]
        window = len(cells)
        ttt_all = {thr: [] for thr in THRESHOLDS}
        for r in runs:
            cost = -np.array([t["reward"] for t in r["trials"]])
            ref = -np.array([t["reward"] for t in ref_by_seed[r["seed"]]["trials"]])
            cr = cycle_ratio(cost, ref, window)
            for thr in THRESHOLDS:
                ttt_all[thr].append(trials_to(cr, thr))
        lines.append(
            f"| **all** | | {all_final:.4f} | {hc_all:.4f} | {all_final / hc_all:.2f} | "
            f"{_reached(ttt_all[1.5])} | {_reached(ttt_all[3.0])} |"
        )
        off = [sum(t["off_road"] for t in r["trials"]) for r in runs]
        last_off = [
            max([t["trial"] for t in r["trials"] if t["off_road"]], default=0) for r in runs
        ]
        supervised = _supervised_share(runs)
        lines += [
            "",
            f"Trials to a threshold: per cell, the first training trial (counting all trials) "
            f"whose cost is within the threshold of the hand-coded cost on the same trial; "
            f"**all**: the first trial at which the cost of the last {window} trials (one "
            "schedule cycle) is within it. Training trials include exploration. "
            f"Greedy cost over all cells / hand-coded, per seed: "
            f"{[round(x, 2) for x in seed_ratio]} ({_mean_band(seed_ratio)}). Steering chatter "
            f"(RMS step-to-step change after the first {CHATTER_SKIP // 10} s of each evaluation "
            f"trial), per seed: {[round(x, 2) for x in chatter]} mrad (hand-coded: "
            f"{hc_chatter * 1e3:.2f} mrad). "
            f"Off-road trials per seed: {off}; last off-road trial per seed: {last_off}. "
            + (
                f"Steps the supervisor's fallback drove, per seed: all trials {supervised['all']} "
                f"%, after trial 100 {supervised['after_100']} %. "
                if supervised
                else ""
            )
            + f"Instances at the end: {[r['instances'] for r in runs]}. "
            f"Wall time per seed: {[round(r['wall']) for r in runs]} s; CPU time per training "
            f"trial (median, per seed): {[_cpu_per_trial(r) for r in runs]} s (hand-coded: "
            f"{[_cpu_per_trial(r) for r in ref_by_seed.values()]} s)."
            + (
                " Planner: updates per seed "
                f"{[r['planner']['updates'] for r in runs]}, skipped (no support) "
                f"{[r['planner']['skipped'] for r in runs]}."
                if runs and runs[0].get("planner")
                else ""
            ),
            "",
        ]
        info.update(
            final_mean=all_final,
            ratio=all_final / hc_all,
            ratio_per_seed=seed_ratio,
            chatter_mrad=chatter,
            off_road=off,
            last_off_road=last_off,
            trials_to_all={str(k): v for k, v in ttt_all.items()},
            supervised_percent=supervised,
        )
        summary["learners"][name] = info
    lines += _control_rows(args, cells, hc_final, summary)
    return "\n".join(lines), summary


def _control_rows(args, cells, hc_final: dict[str, float], summary: dict) -> list[str]:
    """The no-learning control rows (ibrl_controller.evaluation.control_laws) on the same
    evaluation trials: what a simple law gets without learning."""
    from ibrl_controller.evaluation import control_laws

    hc_all = float(np.mean(list(hc_final.values())))
    rows = []
    params = args.controller_params  # the lane_rate laws use the run's action box if it has one
    rate_run = params.get("steering_action") == "lateral_acceleration"
    box = float(params.get("lateral_acceleration_range", 8.0)) if rate_run else 8.0
    for name, law in control_laws(box).items():
        final, chatter = evaluate_greedy(args, law, cells)
        ratio = float(np.mean(list(final.values()))) / hc_all
        summary.setdefault("controls", {})[name] = dict(final=final, ratio=ratio, chatter=chatter)
        rows.append(f"`{name}` {ratio:.3g}x, chatter {chatter * 1e3:.2f} mrad")
    return [f"No-learning controls, same evaluation trials, all cells: {'; '.join(rows)}.", ""]


def _mean_band(values: list[float]) -> str:
    """'mean ± 95 % t-interval half-width' over seeds."""
    mean, low, _ = _band(np.asarray(values, dtype=float)[:, None])
    return f"{mean[0]:.3g}" if len(values) < 2 else f"{mean[0]:.3g} ± {mean[0] - low[0]:.2g}"


def _cpu_per_trial(run: dict) -> float:
    """Median CPU seconds per trial of a run (its worker process alone; nan: not recorded)."""
    cpu = [t["cpu"] for t in run["trials"] if "cpu" in t]
    return round(float(np.median(cpu)), 2) if cpu else math.nan


def _band(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds and a 95 % t-interval (no band for one seed)."""
    from scipy import stats

    mean = rows.mean(axis=0)
    n = rows.shape[0]
    if n < 2:
        return mean, mean, mean
    half = stats.t.ppf(0.975, n - 1) * rows.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


def plot(results: list[dict], args, path: Path) -> None:
    """Top: cost per trial (log), mean over seeds with a 95 % t-band (the band's lower edge is
    floored at 1e-4 for the log axis). Bottom: per seed, the cost of the last schedule cycle (one
    trial per track x speed) over the hand-coded cost of the very same trials (same start
    offsets), mean over seeds with a 95 % band: the ratio the 'all' row's trials-to-threshold
    uses. A per-trial ratio is dominated by the trials whose start offset happens to be ~0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    trials = np.arange(1, args.trials + 1)
    cost = {}
    for name in ["handcoded", *args.learners]:
        runs = sorted((r for r in results if r["name"] == name), key=lambda r: r["seed"])
        cost[name] = np.array([[-t["reward"] for t in r["trials"]] for r in runs])
        mean, lo, hi = _band(cost[name])
        label = f"{LABELS.get(name, name)} ({len(runs)} seeds)"
        (line,) = ax.plot(trials, mean, lw=1.2, label=label)
        ax.fill_between(trials, np.maximum(lo, 1e-4), hi, color=line.get_color(), alpha=0.2)
        if name != "handcoded":
            window = len(args.tracks) * len(args.speeds)
            ratio = np.array(
                [cycle_ratio(c, h, window) for c, h in zip(cost[name], cost["handcoded"])]
            )
            mean, lo, hi = _band(ratio)
            (line,) = bx.plot(trials, mean, lw=1.2, color=line.get_color(), label=label)
            bx.fill_between(trials, np.maximum(lo, 0.1), hi, color=line.get_color(), alpha=0.2)
    for thr in THRESHOLDS:
        bx.axhline(thr, color="grey", ls="--", lw=0.8)
    bx.axhline(1.0, color="C0", lw=0.8, label="hand-coded")
    ax.set_yscale("log")
    bx.set_yscale("log")
    bx.set_xlabel("trial")
    ax.set_ylabel("cost per trial = -reward")
    bx.set_ylabel("cost / hand-coded cost\n(last schedule cycle, same trials)")
    ax.set_title(
        f"Lane following, {args.dynamics} dynamics; {'/'.join(args.tracks)} x "
        f"{'/'.join(f'{v:g}' for v in args.speeds)} m/s cycled, {args.trial_time:g} s trials\n"
        "training trials (with exploration), mean over seeds, 95% band, unsmoothed",
        fontsize=10,
    )
    for a in (ax, bx):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- main ----------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=3, help="number of seeds")
    p.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="seeds first..first+n-1 (held-out seeds: a range no setting was chosen on)",
    )
    p.add_argument("--trials", type=int, default=120, help="training trials per seed")
    p.add_argument("--trial-time", type=float, default=60.0, help="[s] per trial")
    p.add_argument("--tracks", nargs="+", default=list(TRACKS))
    p.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS))
    p.add_argument("--eval-trials", type=int, default=2, help="greedy trials per cell at the end")
    p.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    p.add_argument("--learners", nargs="+", default=["model_free"], choices=sorted(LEARNERS))
    p.add_argument("--config", default=str(ROOT / "config" / "ibrl_controller.yaml"))
    p.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="controller override (learner.<key> for the learner)",
    )
    p.add_argument("--planner-config", default=str(ROOT / "config" / "planner.yaml"))
    p.add_argument(
        "-P",
        "--planner-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="planner override (PlannerConfig field), for the planning learners",
    )
    runner.add_arguments(p)
    runner.add_checkpoint_argument(p)
    p.add_argument("--out-dir", default=str(ROOT / "docs" / "img"))
    p.add_argument("--smoke", action="store_true", help="tiny run (< 1 min): pipeline check")
    p.add_argument("--replot", metavar="JSON", help="only redraw the plot from a saved run")
    args = p.parse_args(argv)
    if args.smoke:
        args.seeds, args.trials, args.trial_time = 2, 4, 8.0
        args.tracks, args.speeds, args.eval_trials = ["oval", "winding"], [25.0], 1
    args.stem = f"figure4_{args.dynamics}"  # output file names
    if args.first_seed < 0:
        p.error("--first-seed must be >= 0")
    if args.seeds < 1 or args.trials < 1 or args.workers < 1 or args.eval_trials < 1:
        p.error("--seeds, --trials, --workers and --eval-trials must be >= 1")
    return args


def run_header(script: str, command: str, wall: float, where: str, extra: str = "",
               sweep: runner.SweepResult | None = None) -> str:  # fmt: skip
    """First lines of a results table: the command that produced it, wall time (of this
    invocation; runs saved by an earlier one are counted), where it ran, CPU time, date."""
    runs = ""
    if sweep is not None:
        saved = f", {sweep.reused} saved by an earlier invocation" if sweep.reused else ""
        runs = f" {len(sweep.values)} runs{saved}, CPU time of the runs {sweep.cpu:.0f} s."
    return (
        f"Command: `.venv/bin/python bench/experiments/{script} {command}`  \n{extra}"
        f"Wall time: {wall:.0f} s, {where}.{runs} Date: {time.strftime('%Y-%m-%d')}.\n\n"
    )


def write_report(stem: Path, header: str, table: str, data: dict) -> None:
    """<stem>.md (header + table) and <stem>.json (the raw data behind it)."""
    stem.with_suffix(".md").write_text(header + table + "\n", encoding="utf-8")
    stem.with_suffix(".json").write_text(
        json.dumps(data, indent=1, default=float), encoding="utf-8"
    )


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        saved = json.loads(Path(args.replot).read_text(encoding="utf-8"))
        for key in ("trials", "tracks", "speeds", "trial_time", "learners", "dynamics", "stem"):
            setattr(args, key, saved["args"].get(key, getattr(args, key)))
        plot(saved["runs"], args, out / f"{args.stem}.png")
        return 0
    resolve_configs(args)
    opts = runner.options(args)
    t0 = time.perf_counter()
    # the longest runs (planning) first, so the last ones to finish are short
    order = sorted(args.learners, key=lambda n: n == "model_free")
    runs = [
        runner.Run(f"{name}-seed{s}", run_one, (name, s, args), args.checkpoint_every, SELECTORS)
        for name in [*order, "handcoded"]
        for s in seed_range(args)
    ]
    with runner.session(opts):
        sweep = runner.run_sweep("figure4", runs, out / f"{args.stem}_runs", opts)
    results = sweep.values
    table, summary = analyse(results, args)
    command = " ".join(sys.argv[1:] if argv is None else argv)
    header = run_header("figure4.py", command, time.perf_counter() - t0, runner.where(opts),
                        sweep=sweep)  # fmt: skip
    write_report(out / args.stem, header, table,
                 dict(args=vars(args), summary=summary, runs=results))  # fmt: skip
    plot(results, args, out / f"{args.stem}.png")
    print(table)
    print(f"wrote {out / args.stem}.png, .md, .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(runner.guarded(main))
