"""Benchmark: master overhead. The same plant + disturbance-schedule system (1) through the
FMUs and the master, (2) through the same FMUs in a hand-written loop of raw FMI calls (no
status checks, no recording), (3) in-process
with the library objects. Run: ``python benchmarks/bench_master.py [--seconds 10]``.
"""

import argparse
import ctypes
import tempfile
import time
from pathlib import Path

from fmus.build import build_all
from plant import BallbotPlant, InitialState
from plant.disturbance import DisturbanceSchedule
from scenarios.engine.fmu import FmuInstance
from scenarios.engine.master import run
from scenarios.format.scenario import load_scenario

H = 1e-3
SCENARIO = """
step = 0.001
stop = {stop}
record = ["plant.b3", "plant.omega_b", "plant.p"]
connections = [["push.tau_dist", "plant.tau_dist"]]
[components.push]
fmu = "DisturbanceSchedule"
parameters = {{ shape = "pulse", start = 1.0, duration = 0.2, amplitude = [-2.0, 0.0, 0.0] }}
[components.plant]
fmu = "BallbotPlant"
parameters = {{ theta0 = [2.9, 0.2, 0.1] }}
inputs = {{ tau = [0.0, 0.0, 0.0] }}
"""


def bench_master(fmu_dir, seconds, tmp):
    path = Path(tmp) / "bench.toml"
    path.write_text(SCENARIO.format(stop=seconds))
    sc = load_scenario(path, fmu_dir)
    t = time.perf_counter()
    res = run(sc)
    assert res.status == "ok", res.message
    return (time.perf_counter() - t) / sc.n_steps


def bench_raw(fmu_dir, seconds):
    push = FmuInstance(fmu_dir / "DisturbanceSchedule.fmu", "push")
    push.initialize(parameters={"shape": "pulse", "start": 1.0, "duration": 0.2, "amplitude[1]": -2.0})
    plant = FmuInstance(fmu_dir / "BallbotPlant.fmu", "plant")
    plant.initialize(parameters={"theta0[1]": 2.9, "theta0[2]": 0.2, "theta0[3]": 0.1})
    a, b = push.slave, plant.slave
    ca, cb, da, db = a.component, b.component, a.dll, b.dll  # raw ctypes calls, as the master
    dvr = (ctypes.c_uint * 3)(*[push.vr(f"tau_dist[{i}]") for i in (1, 2, 3)])
    ivr = (ctypes.c_uint * 3)(*[plant.vr(f"tau_dist[{i}]") for i in (1, 2, 3)])
    names = [f"b3[{i}]" for i in (1, 2, 3)] + [f"omega_b[{i}]" for i in (1, 2, 3)] + ["p[1]", "p[2]"]
    ovr = (ctypes.c_uint * len(names))(*[plant.vr(n) for n in names])
    d, o = (ctypes.c_double * 3)(), (ctypes.c_double * len(names))()
    n = int(round(seconds / H))
    t = time.perf_counter()
    for k in range(n):
        tk = k * H
        da.fmi2DoStep(ca, tk, H, 1)
        da.fmi2GetReal(ca, dvr, 3, d)
        db.fmi2SetReal(cb, ivr, 3, d)
        db.fmi2DoStep(cb, tk, H, 1)
        db.fmi2GetReal(cb, ovr, len(names), o)
        _ = o[:]
    dt = (time.perf_counter() - t) / n
    push.free()
    plant.free()
    return dt


def bench_library(seconds):
    plant = BallbotPlant(initial=InitialState(theta0=(2.9, 0.2, 0.1)), warn=lambda m: None)
    push = DisturbanceSchedule(shape="pulse", start=1.0, duration=0.2, amplitude=(-2.0, 0.0, 0.0)).validate()
    n = int(round(seconds / H))
    y = plant.output_layout.split(plant.y)  # named views of the outputs the core writes in place
    t = time.perf_counter()
    for k in range(n):
        plant.advance(H, tau_dist=push.value(k * H))
        _ = y["b3"].copy(), y["omega_b"].copy(), y["p"].copy()
    return (time.perf_counter() - t) / n


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp) / "fmus"
        build_all(fmu_dir, names=["BallbotPlant", "DisturbanceSchedule"])
        bench_library(0.01)
        master = bench_master(fmu_dir, args.seconds, tmp)
        raw = bench_raw(fmu_dir, args.seconds)
        lib = bench_library(args.seconds)
    print(f"plant + disturbance schedule, 1 ms step, {args.seconds:g} s simulated")
    for name, dt in (
        ("library objects in-process", lib),
        ("FMUs, hand-written raw fmpy loop", raw),
        ("FMUs through the master (recording 8 signals)", master),
    ):
        print(
            f"{name:48s} {dt * 1e6:7.1f} us/step {H / dt:6.1f}x real time  {dt / lib:5.2f}x library  "
            f"{dt / raw:5.2f}x raw loop"
        )


if __name__ == "__main__":
    main()
