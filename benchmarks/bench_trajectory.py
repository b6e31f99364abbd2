"""Benchmark: planning time of the trajectory planner and the closed loop through the master.

- plans the circle of scenarios/catalogue/circle-planned-frictionless.toml (its path, lead-in and horizon,
  the nominal model, from upright at rest at the origin) with the library (the same C as the
  TrajectoryController FMU), for Jacobian strides of 1, 5 and 10 samples: seconds, iterations, the
  plan's RMS error against the circle after the lead-in and its largest difference in p from the
  default stride's plan;
- runs circle-planned-frictionless through the FMUs and the master: the whole run's wall time, the
  plan's share (the same plan in-process) and the real-time factor of the loop without it.

Run: ``python benchmarks/bench_trajectory.py [--repeat 3]``. Prints the figures that go into
docs/benchmarks.md.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import tomllib

from controller.reference import Reference
from controller.trajectory import PlanParams, TrackingWeights, plan_trajectory, traj_struct
from fmus.build import build_all
from plant import BallbotModel, BallbotParams
from scenarios.engine.master import run
from scenarios.format.scenario import SCENARIO_DIR, load_scenario

SCENARIO = SCENARIO_DIR / "circle-planned-frictionless.toml"


def plan(stride):
    ctrl = tomllib.loads(SCENARIO.read_text())["components"]["ctrl"]["parameters"]
    path = Reference(kind=ctrl["kind"], radius=ctrl["radius"], rate=ctrl["rate"])
    pp = PlanParams(lead_in=ctrl["lead_in"], horizon=ctrl["horizon"], jacobian_stride=stride)
    model = BallbotModel(BallbotParams())
    start = np.concatenate([np.eye(3).ravel(), np.zeros(8)])  # upright at rest at the origin
    return plan_trajectory(model, traj_struct(path, pp, TrackingWeights(), 1e-3, 1e-3), start)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    base = plan(5)
    print(
        "| Jacobian stride | planning time [s] (median, min-max) | iterations "
        "| plan RMS error after the lead-in [m] | max |p - p(stride 5)| [m] |"
    )
    print("|---|---|---|---|---|")
    for stride in (1, 5, 10):
        plans = [plan(stride) for _ in range(args.repeat)]
        secs = [p.seconds for p in plans]
        dp = float(np.max(np.linalg.norm(plans[0].p - base.p, axis=1)))
        print(
            f"| {stride} | {statistics.median(secs):.2f} ({min(secs):.2f}-{max(secs):.2f}) | "
            f"{plans[0].info['iterations']:.0f} | {plans[0].info['rms_error']:.2e} | {dp:.1e} |"
        )
    with tempfile.TemporaryDirectory() as d:
        build_all(Path(d), names=["TrajectoryController", "BallbotPlant", "PerfectObserver", "ReferenceGenerator"])
        walls = []
        for _ in range(args.repeat):
            sc = load_scenario(SCENARIO, Path(d))
            t0 = time.perf_counter()
            res = run(sc)
            walls.append(time.perf_counter() - t0)
            assert res.status == "ok", res.message
        wall = statistics.median(walls)
        planning = statistics.median(plan(5).seconds for _ in range(args.repeat))
        span = sc.stop - sc.start
        print(
            f"\ncircle-planned-frictionless through the master: {wall:.2f} s for {span:g} s "
            f"({span / wall:.1f}x real time with the plan), of which the plan {planning:.2f} s: "
            f"the loop without it {span / (wall - planning):.1f}x real time"
        )


if __name__ == "__main__":
    main()
