"""Train the IBRL learner on Gymnasium's Pendulum-v1 (continuous state and action).

    .venv/bin/python examples/ibrl_pendulum.py --steps 10000 --seed 0      # with planning
    .venv/bin/python examples/ibrl_pendulum.py --episodes 60 --seed 0 --no-plan
    .venv/bin/python examples/ibrl_pendulum.py --set gamma=0.95 --set value_estimator=single

Planning (on unless --no-plan): a Planner on the learner running Dyna (50 backups per step of
random stored pairs, each through the planner's value propagation with its support and bound
guards) on the pendulum DBN (PENDULUM_MODEL: the dynamics are linear in these product terms of
(cos, sin, thdot, torque) to first order in dt; the reward -(theta^2 + 0.1 thdot^2 + 0.001
u^2) fitted on cos, cos^2, thdot^2, torque^2, since theta^2 is no linear function of the
observation), reward_max 0 for learner and planner (every Pendulum reward is <= 0). Other
planners (docs/results.md compares them): --set-planner outcomes=observed (Dyna on recorded
real transitions), --set-planner strategy=prioritized_sweeping --set-planner
budget_updates=500 (the batched sweep). --set-planner overrides any planner parameter.

Prints the return of every training episode (a random policy gets about -1200 per episode),
then the mean return of greedy evaluation episodes (no learning) and the learner's counters.

--replay R adds value propagation through the planner-facing API: after each episode, R x (episode
length) recorded real transitions are backed up again with ``q.backup`` (Dyna-style replay with
the recorded transitions as the model; the paper's Section 2 uses a learned DBN model instead).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "ibrl_controller"))

import gymnasium as gym
import numpy as np
import yaml

from ibrl_controller.learner import IBRLAgent, LearnerConfig

# Settings used for the result in docs/learner.md (the rest are the library defaults).
PENDULUM = {
    "gamma": 0.95,
    "bandwidth": 0.15,  # state dimensions (scaled units)
    "action_bandwidth": 0.5,  # smoother along the action
    "tau_d": 0.6,
    "visit_exponent": 0.0,
    "trace_lambda": 0.9,
    "alpha_initial": 0.5,
    "epsilon_initial": 0.3,
    "epsilon_decay": 0.05,
    "exploration_sigma": 0.5,
    "reward_max": 0.0,  # every Pendulum reward is <= 0: no stored value above 0
}


# The pendulum DBN (ibrl_controller.planning.dbn syntax), with observation names cos, sin, thdot.
PENDULUM_MODEL = {
    "structure": [
        "cos' <- cos, sin*thdot, sin*sin, sin*torque",
        "sin' <- sin, cos*thdot, cos*sin, cos*torque",
        "thdot' <- thdot, sin, torque",
        "reward <- cos, sq(cos), sq(thdot), sq(torque)",
    ],
    "terminal": "",
    "reward_max": 0.0,
    # Dyna's per-pair backups (fresh argsups): the batched sweep does less here (docs/results.md)
    "strategy": "dyna",
    "backup": "single",
    "outcomes": "model",
    "budget_updates": 50,
}


def make_planner(agent: IBRLAgent, overrides: dict):
    """The planner (PENDULUM_MODEL, then `overrides`) on the agent's learner."""
    from ibrl_controller.planning import Planner, PlannerConfig

    cfg = PlannerConfig.from_dict({**PENDULUM_MODEL, **overrides})
    return Planner.build(
        agent.learner,
        cfg,
        state_names=("cos", "sin", "thdot"),
        action_names=("torque",),
        state_scale=np.array([1.0, 1.0, 8.0]),
    )


def train_with_replay(agent: IBRLAgent, env, args, report) -> list[float]:
    """Online learning (agent.step) plus, after each episode, backups of recorded transitions."""
    learner, q = agent.learner, agent.learner.q
    rng = np.random.default_rng(args.seed + 1)
    buf: list[tuple[np.ndarray, float, np.ndarray, bool]] = []
    returns = []
    for ep in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + ep)
        learner.begin_episode()
        action, ret, done = learner.step(obs, 0.0), 0.0, False
        while not done:
            nxt, reward, term, trunc, _ = env.step(action)
            buf.append((np.concatenate([obs, action]), float(reward), nxt, bool(term)))
            ret += float(reward)
            done = term or trunc
            if done:
                learner.step(nxt, reward, terminal=term, truncated=not term)
            else:
                action = learner.step(nxt, reward)
            obs = nxt
        buf = buf[-50_000:]
        for i in rng.integers(len(buf), size=int(args.replay * 200)):
            x, r, s2, term = buf[i]
            q.backup(x, r, s2, terminal=term)
        returns.append(ret)
        report(ep, ret)
    return returns


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--episodes", type=int, default=None, help="training episodes")
    ap.add_argument(
        "--steps",
        type=int,
        default=None,
        help="training environment steps (instead of --episodes; default 10000)",
    )
    ap.add_argument("--no-plan", dest="plan", action="store_false", help="model-free: no planner")
    ap.add_argument(
        "--set-planner",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a PlannerConfig field (YAML value), repeatable",
    )
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a LearnerConfig field (YAML value), repeatable",
    )
    ap.add_argument(
        "--replay",
        type=float,
        default=0.0,
        help="backups of recorded transitions per real step, after each episode",
    )
    ap.add_argument("--save", type=Path, help="save the trained learner here (.npz)")
    args = ap.parse_args()

    if args.episodes is not None and args.steps is not None:
        ap.error("give --episodes or --steps, not both")
    if args.episodes is None and args.steps is None:
        args.steps = 10_000
    if args.replay > 0 and args.episodes is None:
        ap.error("--replay needs --episodes")

    def parse(items: list[str]) -> dict:
        out = {}
        for item in items:
            key, sep, value = item.partition("=")
            if not sep:
                ap.error(f"expected KEY=VALUE, got {item!r}")
            out[key] = yaml.safe_load(value)
        return out

    try:
        cfg = LearnerConfig.from_dict({**PENDULUM, **parse(args.set)})
    except ValueError as exc:
        ap.error(str(exc))
    env = gym.make("Pendulum-v1")
    agent = IBRLAgent.from_env(env, cfg, seed=args.seed)
    if args.plan:
        try:
            agent.planner = make_planner(agent, parse(args.set_planner))
        except ValueError as exc:
            ap.error(str(exc))
    t0 = time.perf_counter()

    def report(i: int, ret: float) -> None:
        q = agent.learner.q
        print(
            f"episode {i + 1:4d}  return {ret:9.1f}  instances {q.count:6d}  "
            f"epsilon {agent.learner.epsilon:.3f}",
            flush=True,
        )

    if args.replay > 0:
        returns = train_with_replay(agent, env, args, report)
    else:
        returns = agent.train(env, args.episodes, seed=args.seed, callback=report,
                              steps=args.steps)  # fmt: skip
    train_s = time.perf_counter() - t0
    evals = agent.evaluate(env, args.eval_episodes, seed=10_000 + args.seed)
    last10 = float(np.mean(returns[-10:]))
    print(f"training: {len(returns)} episodes, {agent.steps} steps in {train_s:.0f} s; "
          f"mean of the last 10: {last10:.1f}")  # fmt: skip
    if agent.planner is not None:
        st = agent.planner.stats
        print(f"planner: {st.updates} backups, model error {st.model_error:.4f} (scaled RMS)")
    print(
        f"greedy evaluation over {args.eval_episodes} episodes: mean {np.mean(evals):.1f}, "
        f"min {np.min(evals):.1f}, max {np.max(evals):.1f}"
    )
    summary = agent.learner.summary()
    print(json.dumps({k: v for k, v in summary.items() if k != "sigma_diag"}, default=float))
    if args.save:
        agent.learner.save(args.save)
        print(f"saved to {args.save}")
    print(f"greedy mean return: {np.mean(evals):.1f}")


if __name__ == "__main__":
    main()
