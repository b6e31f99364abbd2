"""Benchmark: the native plant FMU in an fmpy loop vs the same integration through the library.

Run: ``python benchmarks/bench_plant.py [--seconds 10] [--fmu PATH]``. Builds the native
BallbotPlant FMU (FMI 2, linux64 binary only) from the current sources into a temporary folder
unless ``--fmu`` names one, then prints microseconds per 1 ms communication step and the
real-time factor of (a) the library ``BallbotPlant.advance(1e-3, tau)`` (the C core through
ctypes), (b) the FMU stepped with raw ctypes FMI calls (fmpy's loaded ``fmi2SetReal``,
``fmi2DoStep``, ``fmi2GetReal`` on preallocated buffers, as the master calls them), reading 1
output or all 44 real outputs, and (c) for comparison the same 1-output loop through fmpy's
Python wrappers of those functions (``FMU2Slave.fmi2SetReal`` etc., which check each status).
The numbers go into docs/benchmarks.md.
"""

import argparse
import ctypes
import logging
import math
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from fmus.native.build import build_native_fmu
from plant import OUTPUTS, BallbotPlant, InitialState
from scenarios.engine.fmu import FmuInstance

H = 1e-3
INITIAL = InitialState(theta0=tuple(math.radians(a) for a in (170.0, 20.0, 10.0)), omega_b0=(0.2, 0.1, 0.05))
#: the old figure of the library (numba kernels, docs/benchmarks.md before the C core), µs per step
OLD_LIBRARY_US = 16.8


def torque(k):
    return (0.2 * math.sin(0.01 * k), -0.1, 0.05)


def bench_library(n):
    plant = BallbotPlant(initial=INITIAL, warn=lambda m: None)
    plant.advance(H)  # warm-up (first call, caches)
    t = time.perf_counter()
    for k in range(n):
        plant.advance(H, torque(k))
        y = plant.y
    return (time.perf_counter() - t) / n, y


def bench_fmu(path, n, read_all, wrapped=False):
    f = FmuInstance(path, "bench")
    f.initialize(
        parameters={f"theta0[{i + 1}]": v for i, v in enumerate(INITIAL.theta0)}
        | {f"omega_b0[{i + 1}]": v for i, v in enumerate(INITIAL.omega_b0)}
    )
    s = f.slave
    # preallocated ctypes buffers; raw ctypes functions of the FMU's binary as the master uses
    # them (argument types set by fmpy), or fmpy's Python wrappers of the same functions
    fns = s if wrapped else s.dll
    set_real, do_step, get_real, c = fns.fmi2SetReal, fns.fmi2DoStep, fns.fmi2GetReal, s.component
    tau_vr = (ctypes.c_uint * 3)(*[f.vr(f"tau[{i}]") for i in (1, 2, 3)])
    tau_val = (ctypes.c_double * 3)()
    names = [name for name, _, _ in OUTPUTS.scalars()] if read_all else ["b3[3]"]
    out_vr = (ctypes.c_uint * len(names))(*[f.vr(name) for name in names])
    out_val = (ctypes.c_double * len(names))()
    s.doStep(0.0, H)
    t = time.perf_counter()
    for k in range(n):
        tau_val[:] = torque(k)
        set_real(c, tau_vr, 3, tau_val)
        do_step(c, (k + 1) * H, H, 1)
        get_real(c, out_vr, len(names), out_val)
        y = out_val[:]
    dt = (time.perf_counter() - t) / n
    f.free()
    return dt, y


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per measurement")
    ap.add_argument("--fmu", type=Path, help="an FMI 2 BallbotPlant.fmu (default: build one from the sources)")
    args = ap.parse_args()
    n = int(args.seconds / H)
    with tempfile.TemporaryDirectory() as d:
        path = args.fmu or build_native_fmu("BallbotPlant", 2, Path(d), ["linux64"])
        logging.getLogger("ballbot.fmu").setLevel(logging.ERROR)  # the body starts hanging: warnings
        warm = FmuInstance(path, "warmup")
        warm.initialize()
        warm.free()
        lib, y_lib = bench_library(n)
        fmu1, y1 = bench_fmu(path, n, read_all=False)
        fmu_all, y_all = bench_fmu(path, n, read_all=True)
        wrapped, _ = bench_fmu(path, n, read_all=False, wrapped=True)
    b3z = OUTPUTS.index("b3[3]")
    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"communication step 1 ms, internal step = default, {args.seconds:g} s simulated; "
        f"b3z at the end: library {y_lib[b3z]:.12f}, FMU {y1[0]:.12f} (max |library - FMU| over all "
        f"outputs {max(abs(a - b) for a, b in zip(y_lib, y_all, strict=False)):.1e})"
    )
    rows = [
        ("library (BallbotPlant.advance)", lib),
        ("FMU, raw ctypes: setReal tau, doStep, 1 output", fmu1),
        ("FMU, raw ctypes: setReal tau, doStep, all 44 real outputs", fmu_all),
        ("FMU, fmpy's Python wrappers: setReal tau, doStep, 1 output", wrapped),
    ]
    for name, dt in rows:
        print(
            f"{name:60s} {dt * 1e6:8.1f} us/step  {H / dt:6.1f}x real time  {dt / lib:5.2f}x library  "
            f"{dt * 1e6 / OLD_LIBRARY_US:5.2f}x old library ({OLD_LIBRARY_US} us)"
        )


if __name__ == "__main__":
    main()
