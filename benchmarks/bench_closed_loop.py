"""Benchmark: the full geometric closed loop (reference, perfect-state observer, controller, plant)
through FMUs and the master at a 1 ms step, its profile, and the same loop in-process.

Run: ``python benchmarks/bench_closed_loop.py [--seconds 10]``.
"""

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

from controller.geometric import AttitudeGains, GeometricController, PlannerParams
from controller.reference import Reference
from fmus.build import build_all
from plant import BallbotParams, BallbotPlant, InitialState
from scenarios.master import run
from scenarios.scenario import SCENARIO_DIR, load_scenario

FRICTION = dict(D_c1=(0.1,) * 3, D_c2=(0.1,) * 3, D_v1=(0.2,) * 3, D_v2=(1.0, 1.0, 2.0), coulomb_width=0.01)


def in_process(seconds):
    """station-smc-s2 written directly with the library objects."""
    plant = BallbotPlant(
        BallbotParams(**FRICTION),
        initial=InitialState(
            theta0=(0.5235987755982988, 0.6981317007977318, 1.9198621771937625), omega_b0=(0.2, 0.1, 0.05)
        ),
        warn=lambda m: None,
    )
    ctrl = GeometricController(
        AttitudeGains(law="sliding-mode", manifold="S2", eta=50.0), PlannerParams(position_control=True)
    )
    ref = Reference().validate()
    n = int(round(seconds / 1e-3))
    y = plant.output_layout.split(plant.y)  # named views of the outputs the core writes in place
    t = time.perf_counter()
    for k in range(n):
        p, v, a = ref.value(k * 1e-3)
        tau = ctrl.update(plant.R_b, plant.omega_b, plant.omega_s, y["p"], y["v"], p, v, a)
        plant.advance(1e-3, tau)
    return (time.perf_counter() - t) / n


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp) / "fmus"
        build_all(fmu_dir)
        text = (SCENARIO_DIR / "station-smc-s2.toml").read_text().replace("stop = 15.0", f"stop = {args.seconds}")
        path = Path(tmp) / "bench.toml"
        path.write_text(text)
        sc = load_scenario(path, fmu_dir)
        in_process(0.01)
        wall = time.perf_counter()
        res = run(sc)
        wall = time.perf_counter() - wall
        assert res.status == "ok", res.message
        prof = cProfile.Profile()
        prof.enable()
        run(sc)
        prof.disable()
        lib = in_process(args.seconds)
    n = sc.n_steps
    print(f"station-smc-s2 (4 FMUs), 1 ms step, {args.seconds:g} s simulated")
    print(f"  through the master: {wall / n * 1e6:7.1f} us/step, {args.seconds / wall:5.1f}x real time")
    print(f"  in-process library: {lib * 1e6:7.1f} us/step, {1e-3 / lib:5.1f}x real time, ratio {wall / n / lib:4.2f}")
    stats = pstats.Stats(prof)
    total = stats.total_tt
    groups = {
        "plant model (plant.system.advance)": ("system.py", "advance"),
        "controller model (GeometricController.update)": ("geometric.py", "update"),
        "FMU adapters (do_step, get/set_real in fmus/)": ("_slave.py", None),
        "master loop (scenarios/master.py)": ("master.py", None),
    }
    print("  profile (cumulative time of each part, % of the run under the profiler):")
    for label, (fname, func) in groups.items():
        cum = max(
            (v[3] for k, v in stats.stats.items() if k[0].endswith(fname) and (func is None or k[2] == func)),
            default=0.0,
        )
        print(f"    {label:50s} {100 * cum / total:5.1f} %")
    print(f"    total profiled time {total:.2f} s (the profiler itself slows the run)")
    stats.sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
