"""Peers on the same tasks (issue 9.4): what a user would pick instead of IBRL.

Part `classic`: Stanley, pure pursuit and LQR (highway_sim.classic) against the hand-coded
controller. Each classic controller gets the hand-coded controller's tuning procedure and budget
(highway_sim.tune.hill_climb, 15 rounds, step 0.3, objective = mean reward per trial - 100 per
off-road trial, on the hand-coded controller's own tuning set: simple = all built-in tracks at
15/25/35 m/s, 200 s trials; complex = oval/winding_highway/straight/figure_eight at 15-45 m/s,
60 s trials), from the starting gains in classic.py. Then every controller drives
figure_eight/oval/winding/winding_highway x 15/25/35/45 m/s, both dynamics, 200 s trials,
fixed seeds: RMS lateral error over the whole trial and after the first 10 s (the start offset
y0 ~ U(+-0.5 m) dominates the whole-trial figure at these error levels).

Part `learners`: SAC and TD3 (stable-baselines3, on highway_sim.gym_env) and model-free IBRL
(config/ibrl_controller.yaml), simple dynamics, 60 s trials, seeds in parallel, on one task
(`--task TRACK SPEED`, default oval at 25 m/s) or on Figure 4's schedule (`--schedule`: trials
cycle figure_eight/oval/winding x 15/25/35 m/s, tracks fastest, as figure4.py trains). Every
--eval-every environment steps the greedy policy drives --eval-trials fixed-seed trials per
cell (the same for every learner and the hand-coded controller); the cost is summed over the
cells (figure4.py's "all" ratio); "threshold" = the first evaluation whose cost is within 1.5x
the hand-coded cost on those trials (Figure 4's threshold). SB3 settings: library defaults
except net_arch [64, 64] (the 2-core budget: 3x cheaper per update than [256, 256]) and a
fixed observation scaling (ScaledObs below); learner `td3_noise` adds N(0, 0.1) Gaussian
action noise (SB3's TD3 default has none).

    .venv/bin/python bench/experiments/peers.py                       # both parts
    .venv/bin/python bench/experiments/peers.py --part classic
    .venv/bin/python bench/experiments/peers.py --part learners --steps 30000 --seeds 3
    .venv/bin/python bench/experiments/peers.py --part learners --schedule --steps 36000
    .venv/bin/python bench/experiments/peers.py --smoke               # < 20 s

Outputs (--out-dir, default docs/img): peers_classic.{png,md,json}, peers_learners.{png,md,json},
and one result file per run as it finishes in peers_classic_runs/ and peers_learners_runs/ (the
same command resumes; --fresh starts over). Runs are Ray tasks (runner.py: --workers, --address).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import figure4 as f4  # noqa: E402  (puts src/ on sys.path; the helpers reused below)
import numpy as np  # noqa: E402
import runner  # noqa: E402

THRESHOLD = 1.5
CLASSIC_TRACKS = ("figure_eight", "oval", "winding", "winding_highway")
CLASSIC_SPEEDS = (15.0, 25.0, 35.0, 45.0)
CLASSIC_SEEDS = (1000, 1001)
SETTLE_TIME = 10.0  # [s] RMS "after the first 10 s"
# the hand-coded controller's tuning sets (config/handcoded.yaml's comments)
TUNE_SETS = {
    "simple": dict(
        tracks=("oval", "figure_eight", "winding", "straight", "winding_highway"),
        speeds=(15.0, 25.0, 35.0),
        trial_time=200.0,
    ),
    "complex": dict(
        tracks=("oval", "winding_highway", "straight", "figure_eight"),
        speeds=(15.0, 25.0, 35.0, 45.0),
        trial_time=60.0,
    ),
}
LABELS = {
    "handcoded": "hand-coded (ff + PD)",
    "stanley": "Stanley",
    "pure_pursuit": "pure pursuit",
    "lqr": "LQR (ff + DARE)",
    "sac": "SAC (SB3)",
    "td3": "TD3 (SB3)",
    "td3_noise": "TD3 (SB3) + N(0, 0.1) action noise",
    "ibrl": "model-free IBRL",
}


# ---- classic controllers -------------------------------------------------------------------
def drive(sim, ctrl, track: str, speed: float, seed: int) -> dict:
    """One trial: reward, off-road, RMS lateral error whole trial and after SETTLE_TIME."""
    from highway_sim.trial import run_trial

    late = []

    def after_settling(_command, result) -> None:
        if result.observation.time > SETTLE_TIME:
            late.append(result.observation.lateral_offset)

    s = run_trial(sim, ctrl, after_settling, track=track, speed=speed, seed=seed)
    rms_late = math.sqrt(float(np.mean(np.square(late)))) if late else math.nan
    return dict(
        reward=s.total_reward,
        off_road=s.termination_reason == "off_road",
        rms=s.rms_lateral_error,
        rms_after=rms_late,
        duration=s.duration,
    )


def make_controller(name: str, gains: dict | None, dynamics: str):
    from highway_sim.classic import CONTROLLERS
    from highway_sim.handcoded import HandcodedController, HandcodedGains, default_gains

    if name == "handcoded":
        return HandcodedController(HandcodedGains(**gains) if gains else default_gains(dynamics))
    cls, gains_cls, _ = CONTROLLERS[name]
    return cls(gains_cls(**gains) if gains else gains_cls())


def tune_job(name: str, dynamics: str, rounds: int, tune_set: dict) -> dict:
    """Hill-climb one classic controller's gains on one dynamics model's tuning set."""
    from dataclasses import asdict

    from highway_sim.classic import CONTROLLERS
    from highway_sim.simulator import SimConfig, Simulator
    from highway_sim.tune import CRASH_PENALTY, Evaluation, hill_climb

    _, gains_cls, names = CONTROLLERS[name]
    sims = {
        t: Simulator(SimConfig(track=t, dynamics=dynamics, max_trial_time=tune_set["trial_time"]))
        for t in tune_set["tracks"]
    }

    def score(g) -> Evaluation:
        ctrl = make_controller(name, asdict(g), dynamics)
        rows = [
            drive(sims[t], ctrl, t, v, 0) for t in tune_set["tracks"] for v in tune_set["speeds"]
        ]
        mean = float(np.mean([r["reward"] for r in rows]))
        fails = sum(r["off_road"] for r in rows)
        return Evaluation(mean + CRASH_PENALTY * fails / len(rows), mean, fails, len(rows))

    log = []
    cpu = time.process_time()
    best, ev = hill_climb(gains_cls(), score, rounds=rounds, names=names, log=log.append)
    return dict(
        name=name,
        dynamics=dynamics,
        start=asdict(gains_cls()),
        gains=asdict(best),
        objective=ev.objective,
        mean_reward=ev.mean_reward,
        failures=ev.failures,
        trials=ev.trials,
        log=log,
        cpu=time.process_time() - cpu,
    )


def eval_job(name: str, dynamics: str, gains: dict | None, tracks: list, speeds: list,
             seeds: list, trial_time: float) -> dict:  # fmt: skip
    """One controller (tuned gains) on every evaluation track x speed x seed."""
    from highway_sim.simulator import SimConfig, Simulator

    ctrl = make_controller(name, gains, dynamics)
    cells = {}
    for t in tracks:
        sim = Simulator(SimConfig(track=t, dynamics=dynamics, max_trial_time=trial_time))
        for v in speeds:
            cells[f"{t}@{v:g}"] = [drive(sim, ctrl, t, v, s) for s in seeds]
    return dict(name=name, dynamics=dynamics, gains=gains, cells=cells)


def run_classic(args, opts: runner.SweepOptions) -> None:
    from highway_sim.classic import CONTROLLERS

    dyns = args.dynamics
    t0 = time.perf_counter()
    tune_sets = {d: dict(TUNE_SETS[d]) for d in dyns}
    if args.smoke:
        for d in dyns:
            tune_sets[d] = dict(tracks=("oval",), speeds=(25.0,), trial_time=20.0)
    tuned = json.loads(Path(args.reuse_tuning).read_text()) if args.reuse_tuning else []
    have = {(r["name"], r["dynamics"]) for r in tuned}
    runs = [
        runner.Run(f"tune-{n}-{d}", tune_job, (n, d, args.tune_rounds, tune_sets[d]))
        for d in dyns
        for n in CONTROLLERS
        if (n, d) not in have
    ]
    out = Path(args.out_dir)
    print(f"classic: tuning {len(runs)} controller/dynamics pairs ({len(have)} reused)", flush=True)
    folder = out / "peers_classic_runs"
    tuned += runner.run_sweep("peers classic tuning", runs, folder, opts).values
    for r in tuned:
        print(f"  tuned {r['name']:12s} {r['dynamics']:7s} {r['gains']} objective "
              f"{r['objective']:.4f} off-road {r['failures']}/{r['trials']}")  # fmt: skip
    gains = {(r["name"], r["dynamics"]): r["gains"] for r in tuned}
    eruns = [
        runner.Run(f"eval-{n}-{d}", eval_job, (n, d, gains.get((n, d)), args.tracks,
                                               args.speeds, args.classic_seeds, args.trial_time))
        for d in dyns
        for n in ("handcoded", *CONTROLLERS)
    ]  # fmt: skip
    evals = runner.run_sweep("peers classic evaluation", eruns, folder, opts).values
    print(f"classic: evaluated, {time.perf_counter() - t0:.0f} s", flush=True)
    table = classic_table(evals, tuned, args)
    header = _header(args, time.perf_counter() - t0, opts)
    f4.write_report(out / "peers_classic", header, table,
                    dict(args=vars(args), tuned=tuned, evals=evals))  # fmt: skip
    plot_classic(evals, args, out / "peers_classic.png")
    print(table)


def _cell_stats(rows: list[dict]) -> tuple[float, float, float, int]:
    """Mean over seeds of reward, RMS, RMS after 10 s; off-road count."""
    return (
        float(np.mean([r["reward"] for r in rows])),
        float(np.mean([r["rms"] for r in rows])),
        float(np.mean([r["rms_after"] for r in rows])),
        sum(r["off_road"] for r in rows),
    )


def _rms_cell(rows: list[dict]) -> str:
    _, rms, late, off = _cell_stats(rows)
    if off:
        return f"off road ({off}/{len(rows)})"
    return f"{100 * rms:.2f} / {100 * late:.3f}"


def classic_table(evals: list[dict], tuned: list[dict], args) -> str:
    names = ["handcoded", "stanley", "pure_pursuit", "lqr"]
    lines = []
    for d in args.dynamics:
        by = {e["name"]: e for e in evals if e["dynamics"] == d}
        lines += [
            f"**{d} dynamics**: RMS lateral error [cm], whole {args.trial_time:g} s trial / "
            f"after the first {SETTLE_TIME:g} s, mean over {len(args.classic_seeds)} "
            "fixed-seed trials (the same start offsets for every controller); 'off road' = "
            "left the road in that many trials.",
            "",
            "| track | speed [m/s] | " + " | ".join(LABELS[n] for n in names) + " |",
            "|---|---|" + "---|" * len(names),
        ]
        for t in args.tracks:
            for v in args.speeds:
                key = f"{t}@{v:g}"
                cells = [_rms_cell(by[n]["cells"][key]) for n in names]
                lines.append(f"| {t} | {v:g} | " + " | ".join(cells) + " |")
        summary = []
        for n in names:
            rows = [r for key in by[n]["cells"] for r in by[n]["cells"][key]]
            off = sum(r["off_road"] for r in rows)
            ok = [r for r in rows if not r["off_road"]]
            med = np.median([r["rms_after"] for r in ok]) if ok else math.nan
            rew = np.mean([r["reward"] for r in rows])
            summary.append(f"{off}/{len(rows)} off road, median {100 * med:.3f} cm, "
                           f"mean reward {rew:.3f}")  # fmt: skip
        lines.append("| **all** | | " + " | ".join(summary) + " |")
        lines.append("")
    lines += [
        "Tuned gains (highway_sim.tune.hill_climb from the starting values in "
        "highway_sim/classic.py; the hand-coded controller's are config/handcoded.yaml):",
        "",
        "| controller | dynamics | start | tuned | tuning objective | off-road in tuning | "
        "CPU [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    from highway_sim.classic import CONTROLLERS

    for r in sorted(tuned, key=lambda r: (r["dynamics"], r["name"])):
        keys = CONTROLLERS[r["name"]][2]
        start = ", ".join(f"{k} {r['start'][k]:.4g}" for k in keys)
        tuned_gains = ", ".join(f"{k} {r['gains'][k]:.4g}" for k in keys)
        lines.append(
            f"| {LABELS[r['name']]} | {r['dynamics']} | {start} | {tuned_gains} "
            f"| {r['objective']:.4f} | {r['failures']}/{r['trials']} | {r['cpu']:.0f} |"
        )
    return "\n".join(lines)


def plot_classic(evals: list[dict], args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["handcoded", "stanley", "pure_pursuit", "lqr"]
    nd, nt = len(args.dynamics), len(args.tracks)
    fig, axes = plt.subplots(nd, nt, figsize=(3.2 * nt, 3.0 * nd), squeeze=False, sharey=True)
    for i, d in enumerate(args.dynamics):
        by = {e["name"]: e for e in evals if e["dynamics"] == d}
        for j, t in enumerate(args.tracks):
            ax = axes[i][j]
            for k, n in enumerate(names):
                ys, off = [], []
                for v in args.speeds:
                    rows = by[n]["cells"][f"{t}@{v:g}"]
                    _, _, late, o = _cell_stats(rows)
                    ys.append(late if not o else math.nan)
                    off.append(o > 0)
                (line,) = ax.plot(args.speeds, ys, "o-", lw=1.2, ms=4, label=LABELS[n])
                xo = [v for v, o in zip(args.speeds, off) if o]
                ax.plot(xo, [2.0] * len(xo), "x", color=line.get_color(), ms=8 - k)
            ax.set_yscale("log")
            ax.set_title(f"{t}, {d}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            if j == 0:
                ax.set_ylabel("RMS lateral error after 10 s [m]\n(x at 2 m: left the road)")
            if i == nd - 1:
                ax.set_xlabel("speed [m/s]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---- learners ------------------------------------------------------------------------------
# fixed observation scales (gym_env's vector: y, e, kappa, preview kappa x4, speed, yaw rate):
# typical magnitudes, so every input is O(1) for the networks (the raw heading error and
# curvatures are ~1e-2 and would need large first-layer weights)
OBS_SCALE = np.array([0.5, 0.05, 0.01, 0.01, 0.01, 0.01, 0.01, 25.0, 0.5])


def scaled_env(track: str, speed: float, trial_time: float, schedule=None):
    """The project's Gymnasium env (60 s trials) with fixed observation scaling; `schedule`
    (highway_sim.schedule.TrialSchedule) picks each episode's track and speed."""
    import gymnasium as gym
    from gymnasium import spaces

    from highway_sim.gym_env import HighwayLaneFollowEnv
    from highway_sim.simulator import SimConfig

    class ScaledObs(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            low, high = env.observation_space.low, env.observation_space.high
            self.observation_space = spaces.Box(
                (low / OBS_SCALE).astype(np.float32), (high / OBS_SCALE).astype(np.float32)
            )
            self.episode = 0

        def reset(self, *, seed=None, options=None):
            if schedule is not None:
                t, v = schedule.trial(self.episode)
                options = {**(options or {}), "track": t, "speed": v}
            self.episode += 1
            return super().reset(seed=seed, options=options)

        def observation(self, obs):
            return (obs / OBS_SCALE).astype(np.float32)

    base = HighwayLaneFollowEnv(track, speed, "simple", config=SimConfig(max_trial_time=trial_time))
    return ScaledObs(base)


class ControllerSpace:
    """The IBRL controller's observation and action for an SB3 learner (`--sb3-space
    controller`): its state features scaled by their nominal ranges, and its action box mapped
    from [-1, 1] and turned into a steering command by the controller's own conversion (the
    feed-forward, a lateral-acceleration action's inverse model), so SAC sees exactly what IBRL
    sees and acts in the same units."""

    def __init__(self, controller_params: dict):
        from ibrl_controller.controller import ControllerCore, controller_config_from_params

        self.core = ControllerCore(controller_config_from_params(dict(controller_params)))
        lo, hi = self.core.features.nominal_ranges()
        self.centre, self.scale = 0.5 * (hi + lo), 0.5 * (hi - lo)
        self.action_lo, self.action_hi = self.core.action_box()

    def observation(self, obs) -> np.ndarray:
        return ((self.core.features(obs) - self.centre) / self.scale).astype(np.float32)

    def steering(self, obs, a) -> float:
        u = np.clip(np.asarray(a, dtype=np.float64).reshape(-1), -1.0, 1.0)
        action = self.action_lo + 0.5 * (u + 1.0) * (self.action_hi - self.action_lo)
        return self.core.command_from_action(obs, action)[0]


def controller_space_env(env, space: ControllerSpace):
    """`env` (scaled_env) observed and driven in the controller's space (ControllerSpace)."""
    import gymnasium as gym
    from gymnasium import spaces

    class InControllerSpace(gym.Wrapper):
        def __init__(self, inner):
            super().__init__(inner)
            n = len(space.core.features)
            self.observation_space = spaces.Box(-100.0, 100.0, shape=(n,), dtype=np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, shape=(len(space.action_lo),),
                                           dtype=np.float32)  # fmt: skip

        def _raw(self):
            return self.env.unwrapped.sim.observation

        def reset(self, **kw):
            _, info = self.env.reset(**kw)
            return space.observation(self._raw()), info

        def step(self, a):
            max_steering = self.env.unwrapped.config.max_steering
            steering = space.steering(self._raw(), a) / max_steering
            _, r, terminated, truncated, info = self.env.step(np.array([steering], np.float32))
            return space.observation(self._raw()), r, terminated, truncated, info

    return InControllerSpace(env)


class SB3Agent:
    """A stable-baselines3 policy with ControllerCore's begin_trial/step interface, greedy
    (deterministic) actions, the env's own action mapping and speed P controller (or, with a
    ControllerSpace, the controller's observation and action)."""

    def __init__(self, model, max_steering: float = 0.15, speed_gain: float = 1.0,
                 space: ControllerSpace | None = None):  # fmt: skip
        self.model, self.max_steering, self.speed_gain = model, max_steering, speed_gain
        self.space = space

    def begin_trial(self) -> None:
        pass

    def step(self, obs, reward=0.0, terminal=False, truncated=False):
        from highway_sim.gym_env import observation_vector

        if terminal:
            return 0.0, 0.0
        if self.space is not None:
            a, _ = self.model.predict(self.space.observation(obs), deterministic=True)
            steering = self.space.steering(obs, a)
        else:
            x = (observation_vector(obs) / OBS_SCALE).astype(np.float32)
            a, _ = self.model.predict(x, deterministic=True)
            steering = float(np.clip(a[0], -1.0, 1.0)) * self.max_steering
        steering = float(np.clip(steering, -self.max_steering, self.max_steering))
        return steering, self.speed_gain * (obs.target_speed - obs.speed)


def make_sb3(algo: str, env, seed: int, buffer_size: int | None = None):
    import torch
    from stable_baselines3 import SAC, TD3

    torch.set_num_threads(1)
    cls = {"sac": SAC, "td3": TD3, "td3_noise": TD3}[algo]
    kw = dict(policy_kwargs=dict(net_arch=[64, 64]), seed=seed, verbose=0, device="cpu")
    if algo == "td3_noise":  # SB3's TD3 default has no exploration noise at all
        from stable_baselines3.common.noise import NormalActionNoise

        kw["action_noise"] = NormalActionNoise(np.zeros(1), np.full(1, 0.1))
    if buffer_size is not None:
        kw["buffer_size"] = buffer_size
    return cls("MlpPolicy", env, **kw)


class SB3Run:
    """Train in chunks of environment steps; count steps and this process's CPU time."""

    def __init__(self, algo: str, seed: int, env, buffer_size: int | None = None,
                 space: ControllerSpace | None = None):  # fmt: skip
        self.space = space
        self.model = make_sb3(algo, env, seed, buffer_size)
        self.steps, self.cpu, self.wall, self.episodes = 0, 0.0, 0.0, []

    def set_env(self, env) -> None:
        self.model.set_env(env)
        self.model._last_obs = None  # start the next chunk with a reset on the new env

    def train(self, n_steps: int) -> None:
        cpu, wall = time.process_time(), time.perf_counter()
        self.model.learn(n_steps, reset_num_timesteps=False, log_interval=10**9)
        self.cpu += time.process_time() - cpu
        self.wall += time.perf_counter() - wall
        self.steps = int(self.model.num_timesteps)

    def agent(self):
        return SB3Agent(self.model, space=self.space)


class IBRLRun:
    """IBRL trial by trial: model-free (figure4.model_free, --config) unless ``build`` is another
    figure4 learner factory (e.g. figure4.planning("prioritized_sweeping"))."""

    def __init__(self, seed: int, args, sim_seed: int | None = None, build=None):
        from highway_sim.simulator import SimConfig, Simulator

        learner = (build or f4.model_free)(seed, args)
        self.core, self.controller = learner.core, learner.agent
        self.sim = Simulator(
            SimConfig(dynamics="simple", max_trial_time=args.trial_time),
            seed=seed if sim_seed is None else sim_seed,
        )
        self.steps, self.cpu, self.wall, self.trials, self.episodes = 0, 0.0, 0.0, 0, []

    def train_trial(self, track: str, speed: float) -> None:
        from ibrl_controller.training import run_trial

        self.core.cfg.mode = "learn"
        cpu, wall = time.process_time(), time.perf_counter()
        s = run_trial(self.sim, self.controller, track, speed)
        self.cpu += time.process_time() - cpu
        self.wall += time.perf_counter() - wall
        self.steps += s.steps
        self.trials += 1
        off = s.termination_reason == "off_road"
        self.episodes.append(dict(track=track, speed=speed, reward=s.total_reward, off_road=off))

    def agent(self):
        self.core.cfg.mode = "evaluate"  # greedy, no learning
        return self.core


def greedy_cost(args, agent, cells) -> tuple[float, int]:
    """Sum over cells of the mean cost of args.eval_trials fixed-seed trials; off-road count."""
    trials = f4.evaluate_trials(args, agent, cells)
    cost = sum(-float(np.mean([t["reward"] for t in ts])) for ts in trials.values())
    return cost, sum(t["off_road"] for ts in trials.values() for t in ts)


@dataclass
class IBRLTraining:
    """An IBRL learner run between two trials (the learner with its simulator, the
    evaluations so far, when the next one is due), so a checkpoint continues it bit for bit."""

    run: IBRLRun
    curve: list[dict]
    next_eval: int


def learner_job(name: str, seed: int, args, checkpoint=None) -> dict:
    """Train one learner with one seed on args.cells (trial i on schedule cell i mod n);
    greedy evaluation on every cell every eval_every steps. An IBRL run continues from
    `checkpoint`'s state when it holds one and saves it every checkpoint.every trials."""
    from highway_sim.schedule import TrialSchedule

    cells = args.cells
    schedule = TrialSchedule.of(list(dict.fromkeys(t for t, _ in cells)),
                                list(dict.fromkeys(v for _, v in cells)))  # fmt: skip

    def evaluation(run) -> dict:
        cost, off = greedy_cost(args, run.agent(), cells)
        return dict(steps=run.steps, cpu=run.cpu, wall=run.wall, cost=cost, off_road=off)

    wall = time.perf_counter()
    if name == "ibrl":
        state = checkpoint.load() if checkpoint is not None else None
        if state is None:
            run = IBRLRun(seed, args)
            state = IBRLTraining(run, [evaluation(run)], args.eval_every)
        else:
            print(f"continuing from {checkpoint.path} after trial {state.run.trials}", flush=True)
        run, curve = state.run, state.curve
        while run.steps < args.steps:
            run.train_trial(*schedule.trial(run.trials))
            if run.steps >= state.next_eval or run.steps >= args.steps:
                curve.append(evaluation(run))
                state.next_eval += args.eval_every
            if checkpoint is not None and checkpoint.due(run.trials):
                checkpoint.save(state)
        extra = dict(instances=int(run.core.learner.q.count), episodes=run.episodes)
    else:
        track, speed = cells[0]
        env = scaled_env(track, speed, args.trial_time, schedule)
        space = ControllerSpace(args.controller_params) if args.sb3_space == "controller" else None
        if space is not None:
            env = controller_space_env(env, space)
        run = SB3Run(name, seed, env, space=space)
        curve = [evaluation(run)]
        while run.steps < args.steps:
            run.train(min(args.eval_every, args.steps - run.steps))
            curve.append(evaluation(run))
        extra = {}
    return dict(
        name=name, seed=seed, curve=curve, cpu=run.cpu, wall=time.perf_counter() - wall, **extra
    )


def run_learners(args, opts: runner.SweepOptions) -> None:
    t0 = time.perf_counter()
    selectors = frozenset({"seeds", "learners", "part", "reuse_tuning"})
    every = {n: args.checkpoint_every if n == "ibrl" else 0 for n in args.learners}
    runs = [runner.Run(f"{n}-seed{s}", learner_job, (n, s, args), every[n], selectors)
            for n in args.learners for s in range(args.seeds)]  # fmt: skip
    hc_cost, _ = greedy_cost(args, f4._handcoded(), args.cells)
    print(
        f"learners: {len(runs)} runs of {args.steps} steps on {task_name(args)} "
        f"(hand-coded greedy cost {hc_cost:.4f})",
        flush=True,
    )
    out = Path(args.out_dir)
    sweep = runner.run_sweep("peers learners", runs, out / "peers_learners_runs", opts)
    results = sweep.values
    table, summary = learners_table(results, hc_cost, args)
    header = _header(args, time.perf_counter() - t0, opts, sweep)
    f4.write_report(out / "peers_learners", header, table,
                    dict(args=vars(args), handcoded_cost=hc_cost, summary=summary,
                         runs=results))  # fmt: skip
    plot_learners(results, hc_cost, args, out / "peers_learners.png")
    print(table)


def to_threshold(curve: list[dict], hc_cost: float) -> tuple[float, float, float]:
    """(env steps, CPU s, wall s) of training at the first evaluation within THRESHOLD x the
    hand-coded cost; nan when none is."""
    for c in curve:
        if c["cost"] <= THRESHOLD * hc_cost:
            return float(c["steps"]), float(c["cpu"]), float(c["wall"])
    return math.nan, math.nan, math.nan


def task_name(args) -> str:
    if len(args.cells) == 1:
        track, speed = args.cells[0]
        return f"{track} at {speed:g} m/s"
    return f"Figure 4's schedule ({len(args.cells)} track/speed cells)"


def learners_table(results: list[dict], hc_cost: float, args) -> tuple[str, dict]:
    per_cell = " per cell, cost summed over the cells" if len(args.cells) > 1 else ""
    lines = [
        f"Task: {task_name(args)}, simple dynamics, {args.trial_time:g} s trials, "
        f"{args.steps} environment steps per run, greedy evaluation every {args.eval_every} "
        f"steps on {args.eval_trials} fixed-seed trials{per_cell} (hand-coded cost on them "
        f"{hc_cost:.4f}). Threshold: greedy cost <= {THRESHOLD}x hand-coded. CPU = the run's "
        "own process time for training (evaluation excluded).",
        "",
        "| learner | seed | steps to 1.5x | CPU / wall to 1.5x [s] | best greedy (x hand-coded) "
        "| final greedy cost | final / hand-coded | evals off road | CPU / wall total [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for n in args.learners:
        runs = sorted((r for r in results if r["name"] == n), key=lambda r: r["seed"])
        finals = []
        for r in runs:
            steps, cpu, wall = to_threshold(r["curve"], hc_cost)
            final = r["curve"][-1]["cost"]
            best = min(c["cost"] for c in r["curve"][1:]) if len(r["curve"]) > 1 else final
            off = sum(c["off_road"] > 0 for c in r["curve"])
            finals.append(final)
            reached = (
                f"{steps:.0f}" if math.isfinite(steps)
                else f"not reached in {r['curve'][-1]['steps']}"
            )  # fmt: skip
            lines.append(
                f"| {LABELS[n]} | {r['seed']} | {reached} | "
                f"{'-' if not math.isfinite(cpu) else f'{cpu:.0f} / {wall:.0f}'} | "
                f"{best / hc_cost:.2f} | {final:.4f} | {final / hc_cost:.2f} | "
                f"{off}/{len(r['curve'])} | {r['cpu']:.0f} / {r['curve'][-1]['wall']:.0f} |"
            )
        summary[n] = dict(final=finals, ratio=[f / hc_cost for f in finals])
        lines.append(
            f"| **{LABELS[n]}** | mean | | | | {np.mean(finals):.4f} | "
            f"{np.mean(finals) / hc_cost:.2f} | | |"
        )
    return "\n".join(lines), summary


def plot_learners(results: list[dict], hc_cost: float, args, path: Path) -> None:
    """Greedy cost / hand-coded cost against environment steps, every seed (thin) and the
    mean over seeds (thick); unsmoothed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.8))
    for k, n in enumerate(args.learners):
        runs = sorted((r for r in results if r["name"] == n), key=lambda r: r["seed"])
        color = f"C{k + 1}"
        for r in runs:
            x = [c["steps"] for c in r["curve"]]
            ax.plot(x, [c["cost"] / hc_cost for c in r["curve"]], color=color, lw=0.6, alpha=0.5)
        m = min(len(r["curve"]) for r in runs)
        x = [c["steps"] for c in runs[0]["curve"][:m]]
        y = np.mean([[c["cost"] / hc_cost for c in r["curve"][:m]] for r in runs], axis=0)
        ax.plot(x, y, color=color, lw=2, label=f"{LABELS[n]} (mean of {len(runs)} seeds)")
    ax.axhline(THRESHOLD, color="grey", ls="--", lw=0.8, label=f"{THRESHOLD}x hand-coded")
    ax.axhline(1.0, color="C0", lw=0.8, label="hand-coded")
    ax.set_yscale("log")
    ax.set_xlabel("environment steps (0.1 s each)")
    ax.set_ylabel("greedy cost / hand-coded cost")
    ax.set_title(
        f"{task_name(args)}, simple dynamics:\ngreedy policy every {args.eval_every} steps "
        f"({args.eval_trials} fixed-seed {args.trial_time:g} s trials), unsmoothed",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- main ----------------------------------------------------------------------------------
def _header(args, wall: float, opts: runner.SweepOptions, sweep=None) -> str:
    return f4.run_header("peers.py", " ".join(sys.argv[1:]), wall, runner.where(opts),
                         sweep=sweep)  # fmt: skip


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--part", choices=("classic", "learners", "all"), default="all")
    runner.add_arguments(p)
    p.add_argument("--out-dir", default=str(f4.ROOT / "docs" / "img"))
    p.add_argument("--smoke", action="store_true", help="tiny version (< 20 s), for CI")
    g = p.add_argument_group("classic")
    g.add_argument("--dynamics", nargs="+", default=["simple", "complex"])
    g.add_argument("--tracks", nargs="+", default=list(CLASSIC_TRACKS))
    g.add_argument("--speeds", nargs="+", type=float, default=list(CLASSIC_SPEEDS))
    g.add_argument("--tune-rounds", type=int, default=15)
    g.add_argument("--trial-time", type=float, default=200.0, help="classic evaluation trials")
    g.add_argument(
        "--reuse-tuning", metavar="JSON",
        help="tuning results (a list of peers_classic.json 'tuned' entries) to use instead of "
        "tuning those controller/dynamics pairs again",
    )  # fmt: skip
    g = p.add_argument_group("learners")
    g.add_argument("--learners", nargs="+", default=["sac", "td3", "ibrl"])
    g.add_argument("--seeds", type=int, default=3)
    g.add_argument("--steps", type=int, default=30000, help="environment steps per run")
    g.add_argument("--eval-every", type=int, default=3000)
    g.add_argument("--eval-trials", type=int, default=2)
    g.add_argument("--learner-trial-time", type=float, default=60.0)
    g.add_argument("--task", nargs=2, default=["oval", "25"], metavar=("TRACK", "SPEED"))
    g.add_argument(
        "--schedule", action="store_true",
        help="train and evaluate on Figure 4's 9 track/speed cells instead of --task",
    )  # fmt: skip
    runner.add_checkpoint_argument(g, "an IBRL run")
    g.add_argument("--config", default=str(f4.ROOT / "config" / "ibrl_controller.yaml"))
    g.add_argument("-p", "--param", action="append", default=[], help="IBRL override NAME=VALUE")
    g.add_argument("--sb3-space", choices=("gym", "controller"), default="gym",
                   help="SB3's observation and action: the gym env's (raw lane vector, "
                   "tyre angle) or the IBRL controller's (--config: features, action)")  # fmt: skip
    args = p.parse_args(argv)
    args.task = (args.task[0], float(args.task[1]))
    args.cells = (
        [(t, float(v)) for v in f4.SPEEDS for t in f4.TRACKS] if args.schedule else [args.task]
    )
    args.classic_seeds = list(CLASSIC_SEEDS)
    if args.smoke:
        args.dynamics, args.tracks, args.speeds = ["simple"], ["oval", "winding"], [25.0]
        args.tune_rounds, args.trial_time, args.classic_seeds = 1, 20.0, [1000]
        args.seeds, args.steps, args.eval_every, args.eval_trials = 1, 400, 200, 1
        args.learner_trial_time = 10.0
    return args


def learner_args(args: argparse.Namespace) -> argparse.Namespace:
    """The learner part's arguments: the learners' trial length and the simple dynamics (the
    figure4 helpers read trial_time and dynamics)."""
    largs = argparse.Namespace(**vars(args))
    largs.trial_time = args.learner_trial_time
    largs.dynamics = "simple"
    return largs


def main(argv=None) -> int:
    args = f4.resolve_configs(parse_args(argv))  # parameter files read once, here
    opts = runner.options(args)
    Path(args.out_dir).mkdir(parents=True, exist_ok=True)
    with runner.session(opts):
        if args.part in ("classic", "all"):
            run_classic(args, opts)
        if args.part in ("learners", "all"):
            run_learners(learner_args(args), opts)
    print(f"wrote {args.out_dir}/peers_*.png, .md, .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(runner.guarded(main))
