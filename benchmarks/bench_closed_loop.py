"""Benchmark: the full geometric closed loop station-smc-s2 (reference, perfect-state observer,
controller, plant: all native FMUs) at a 1 ms step, four ways in one run:

- through the FMUs and the project's master (fmpy's loading, the master's C stepping loop);
- the same four FMUs driven by the plain C master of docs/examples/run_loop.c (the limit for these
  FMUs: no Python at all);
- the exported package in libcosim from C (docs/examples/run_ssp.c over libcosimc), when
  ``--libcosimc DIR`` names the folder of libcosimc.so (the libcosimpy wheel's ``libcosimc/``);
- the same loop in-process with the library objects (ctypes calls into the same C kernels).

Run: ``python benchmarks/bench_closed_loop.py [--seconds 15] [--repeat 3] [--libcosimc DIR]``.
Prints µs per step and the real-time factor of each (median and range over the repetitions) and
the ratio of the master to the C loop; the numbers go into docs/benchmarks.md.
"""

import argparse
import copy
import re
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from controller.geometric import AttitudeGains, GeometricController, PlannerParams
from controller.reference import Reference
from fmus.build import build_all
from plant import BallbotParams, BallbotPlant, InitialState
from scenarios.engine.master import run
from scenarios.export.c_loop import loop_job
from scenarios.export.ssp import export_ssp
from scenarios.format.scenario import SCENARIO_DIR, load_scenario

ROOT = Path(__file__).resolve().parents[1]
FRICTION = dict(D_c1=(0.1,) * 3, D_c2=(0.1,) * 3, D_v1=(0.2,) * 3, D_v2=(1.0, 1.0, 2.0), coulomb_width=0.01)


def in_process(seconds):
    """station-smc-s2 written directly with the library objects; seconds per step."""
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


def master(sc):
    """Seconds per step of ``run(sc)``: the whole run, and the steps alone (less a one-step run's
    loading, instantiation and initialisation)."""
    one = copy.deepcopy(sc)
    one.stop = sc.start + sc.step
    start = run(one).wall_time
    res = run(sc)
    assert res.status == "ok", res.message
    return res.wall_time / sc.n_steps, (res.wall_time - start) / (sc.n_steps - 1)


def c_loop(exe, job, sc):
    """Seconds per step of run_loop's stepping loop (its own clock) and of the whole process."""
    t = time.perf_counter()
    out = subprocess.run([str(exe), str(job), repr(sc.step), repr(sc.stop), "1000"], capture_output=True, text=True)
    wall = time.perf_counter() - t
    assert out.returncode == 0, out.stderr[-2000:]
    loop = float(re.search(r"loop seconds per step: (\S+)", out.stdout).group(1))
    return loop, wall / sc.n_steps


def libcosim(exe, package, sc):
    """Seconds per step of the whole run_ssp process (libcosim loads, runs and frees)."""
    t = time.perf_counter()
    out = subprocess.run(
        [str(exe), str(package), repr(sc.step), repr(sc.stop), "1000", "plant", "0"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return (time.perf_counter() - t) / sc.n_steps


def spread(values):
    us = sorted(v * 1e6 for v in values)
    return statistics.median(us), us[0], us[-1]


def row(label, values, limit=None):
    med, lo, hi = spread(values)
    ratio = f"   {med / limit:4.2f}x the C loop" if limit else ""
    print(f"  {label:62s} {med:7.2f} us/step ({lo:.2f}-{hi:.2f}), {1e3 / med:6.1f}x real time{ratio}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--libcosimc", type=Path, help="folder of libcosimc.so (libcosimpy's libcosimc/)")
    args = ap.parse_args()
    cc = shutil.which("cc") or shutil.which("gcc")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmu_dir = tmp / "fmus"
        build_all(fmu_dir, names=["BallbotPlant", "GeometricController", "PerfectObserver", "ReferenceGenerator"])
        sc = load_scenario(SCENARIO_DIR / "station-smc-s2.toml", fmu_dir)
        sc.stop = args.seconds
        loop_exe, job = tmp / "run_loop", tmp / "station.job"
        subprocess.run([cc, "-O2", "-o", str(loop_exe), str(ROOT / "docs/examples/run_loop.c"), "-ldl"], check=True)
        job.write_text(loop_job(sc, [("plant", "p[1]")]))
        ssp_exe = None
        if args.libcosimc:
            ssp_exe, package = tmp / "run_ssp", export_ssp(sc, tmp / "station.ssp")
            lib = args.libcosimc.resolve()
            subprocess.run(
                [cc, "-O2", "-o", str(ssp_exe), str(ROOT / "docs/examples/run_ssp.c"), f"-L{lib}", "-lcosimc"]
                + [f"-Wl,-rpath,{lib}"],
                check=True,
            )
        in_process(0.01)
        results = {k: [] for k in ("master", "master steps", "loop", "loop process", "libcosim", "library")}
        for _ in range(args.repeat):
            whole, steps = master(sc)
            results["master"].append(whole)
            results["master steps"].append(steps)
            loop, process = c_loop(loop_exe, job, sc)
            results["loop"].append(loop)
            results["loop process"].append(process)
            if ssp_exe:
                results["libcosim"].append(libcosim(ssp_exe, package, sc))
            results["library"].append(in_process(args.seconds))
    print(f"station-smc-s2 (4 native FMUs), 1 ms step, {args.seconds:g} s simulated, {args.repeat} runs")
    limit = spread(results["loop"])[0]
    row("plain C loop of the four FMUs (run_loop.c, its stepping loop)", results["loop"])
    row("  the same, the whole process (loading, instantiation, exit)", results["loop process"], limit)
    row("through the FMUs and the master, run(scenario) as a whole", results["master"], limit)
    row("  the master's steps alone (less a one-step run)", results["master steps"], limit)
    if results["libcosim"]:
        row("the exported package in libcosim from C (run_ssp.c), whole process", results["libcosim"], limit)
    row("in-process library objects (ctypes into the same C kernels)", results["library"], limit)


if __name__ == "__main__":
    main()
