"""Benchmark: the plant FMU in an fmpy loop vs the same integration through the library.

Run: ``python benchmarks/bench_plant.py [--seconds 10]``. Prints microseconds per 1 ms
communication step and the real-time factor; the numbers go into docs/benchmarks.md.
"""
import argparse
import ctypes
import math
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from fmus.build import build_all
from plant import BallbotPlant, InitialState, OUTPUTS
from scenarios.fmu import FmuInstance

H = 1e-3
INITIAL = InitialState(theta0=tuple(math.radians(a) for a in (170.0, 20.0, 10.0)), omega_b0=(0.2, 0.1, 0.05))


def torque(k):
    return (0.2 * math.sin(0.01 * k), -0.1, 0.05)


def bench_library(n):
    plant = BallbotPlant(initial=INITIAL, warn=lambda m: None)
    plant.advance(H)                       # JIT warm-up
    t = time.perf_counter()
    for k in range(n):
        plant.advance(H, torque(k))
        y = plant.y
    return (time.perf_counter() - t) / n, y


def bench_fmu(path, n, read_all):
    f = FmuInstance(path, "bench")
    f.initialize(parameters={f"theta0[{i + 1}]": v for i, v in enumerate(INITIAL.theta0)}
                 | {f"omega_b0[{i + 1}]": v for i, v in enumerate(INITIAL.omega_b0)})
    s = f.slave
    # preallocated ctypes buffers and fmpy's raw FMI functions, as the master uses them
    tau_vr = (ctypes.c_uint * 3)(*[f.vr(f"tau[{i}]") for i in (1, 2, 3)])
    tau_val = (ctypes.c_double * 3)()
    names = [name for name, _, _ in OUTPUTS] if read_all else ["b3[3]"]
    out_vr = (ctypes.c_uint * len(names))(*[f.vr(name) for name in names])
    out_val = (ctypes.c_double * len(names))()
    s.doStep(0.0, H)
    t = time.perf_counter()
    for k in range(n):
        tau_val[:] = torque(k)
        s.fmi2SetReal(s.component, tau_vr, 3, tau_val)
        s.fmi2DoStep(s.component, (k + 1) * H, H, 1)
        s.fmi2GetReal(s.component, out_vr, len(names), out_val)
        y = out_val[:]
    dt = (time.perf_counter() - t) / n
    f.free()
    return dt, y


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per measurement")
    args = ap.parse_args()
    n = int(args.seconds / H)
    with tempfile.TemporaryDirectory() as d:
        path = [p for p in build_all(Path(d), names=["ballbot_plant"])][0]
        FmuInstance(path, "warmup").free()
        lib, _ = bench_library(n)
        fmu1, _ = bench_fmu(path, n, read_all=False)
        fmu_all, _ = bench_fmu(path, n, read_all=True)
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} "
          f"{platform.python_version()}, numpy {np.__version__}")
    print(f"communication step 1 ms, internal step = default, {args.seconds:g} s simulated")
    rows = [("library (BallbotPlant.advance)", lib), ("FMU via fmpy: setReal tau, doStep, 1 output", fmu1),
            ("FMU via fmpy: setReal tau, doStep, all 44 real outputs", fmu_all)]
    for name, dt in rows:
        print(f"{name:58s} {dt * 1e6:8.1f} us/step  {H / dt:6.1f}x real time  {dt / lib:5.2f}x library")


if __name__ == "__main__":
    main()
