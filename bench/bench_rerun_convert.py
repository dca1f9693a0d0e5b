"""Benchmark: bag -> .rrd conversion (`ibrl rerun`) and the live logger's cost per step.

    .venv/bin/python bench/bench_rerun_convert.py [--messages 100000] [--live-steps 20000]

Writes a synthetic bag of about --messages messages of the stack's topics (rosbags Writer,
MCAP), converts it (columnar send_columns), and prints the time, messages/s and output size;
then times LiveViz.log_step in mode 'save' (buffering plus the amortised batched sends).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MESSAGES_PER_STEP = 4.9  # clock, state, lane, command, reward, stats; early trials end sooner


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--messages", type=int, default=100_000, help="approximate bag size")
    p.add_argument("--steps-per-trial", type=int, default=600)
    p.add_argument("--live-steps", type=int, default=20_000)
    p.add_argument("--repeat", type=int, default=3, help="conversions to time (best is shown)")
    args = p.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("XDG_CONFIG_HOME", f"{tmp}/config")  # no analytics in $HOME
        os.environ.setdefault("XDG_DATA_HOME", f"{tmp}/data")
        from ibrl_controller.viz.convert import convert_bag
        from ibrl_controller.viz.live import LiveViz

        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
        from synthetic_drive import synthesize_drive, write_bag  # test data

        steps = int(args.messages / MESSAGES_PER_STEP)
        trials = max(1, round(steps / args.steps_per_trial))
        t0 = time.perf_counter()
        data = synthesize_drive(trials, args.steps_per_trial, seed=0)
        counts = write_bag(Path(tmp) / "bag", data)
        print(
            f"bag: {sum(counts.values())} messages, {len(data.step['sim_time'])} steps, "
            f"{trials} trials (written in {time.perf_counter() - t0:.1f} s)"
        )

        best = None
        for i in range(args.repeat):
            out = Path(tmp) / f"run{i}.rrd"
            t0, c0 = time.perf_counter(), time.process_time()
            report = convert_bag(Path(tmp) / "bag", out)
            total, cpu = time.perf_counter() - t0, time.process_time() - c0
            if best is None or total < best[0]:
                best = (total, cpu, report)
        total, cpu, report = best
        size = report.output.stat().st_size / 2**20
        print(
            f"convert: {report.messages} messages in {total:.2f} s "
            f"({report.messages / total:,.0f} messages/s; read {report.read_s:.2f} s, "
            f"send+write {report.write_s:.2f} s; CPU {cpu:.2f} s), {size:.1f} MiB .rrd, "
            f"best of {args.repeat}"
        )

        s = data.step
        n = min(args.live_steps, len(s["sim_time"]))
        rows = [
            {
                k: float(s[k][i])
                for k in (
                    "x",
                    "y",
                    "heading",
                    "speed",
                    "lateral_offset",
                    "heading_error",
                    "steering_angle",
                    "steering_command",
                    "reward",
                )
            }
            for i in range(n)
        ]
        viz = LiveViz(mode="save", path=Path(tmp) / "live.rrd")
        per_step = np.empty(n)
        t_all = time.perf_counter()
        for i, r in enumerate(rows):
            t0 = time.perf_counter()
            viz.log_step(
                float(s["sim_time"][i]),
                int(s["trial"][i]),
                int(s["step"][i]),
                x=r["x"],
                y=r["y"],
                heading=r["heading"],
                speed=r["speed"],
                lateral_offset=r["lateral_offset"],
                heading_error=r["heading_error"],
                steering=r["steering_angle"],
                steering_command=r["steering_command"],
                reward=r["reward"],
            )
            per_step[i] = time.perf_counter() - t0
        loop = time.perf_counter() - t_all
        viz.close()
        print(
            f"live log_step: {n} steps, mean {1e6 * per_step.mean():.1f} µs/step "
            f"(median {1e6 * np.median(per_step):.1f} µs, p99 "
            f"{1e6 * np.percentile(per_step, 99):.1f} µs, max {1e3 * per_step.max():.2f} ms "
            f"at a flush), {viz.flushes} flushes, loop {loop:.2f} s"
        )
    headline = {
        "convert_messages_per_s": round(report.messages / total),
        "convert_cpu_s": round(cpu, 3),
        "log_step_median_us": round(1e6 * float(np.median(per_step)), 1),
        "log_step_p99_us": round(1e6 * float(np.percentile(per_step, 99)), 1),
    }
    print(json.dumps(headline))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
