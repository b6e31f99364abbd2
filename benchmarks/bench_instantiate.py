"""Benchmark: time from a fresh extraction of each FMU to a completed initialisation.

Tools such as ``fmpy.simulate_fmu`` and libcosim extract an FMU into a new temporary folder every
time they load it. This measures, for every ``.fmu`` in the FMU folder (and its ``fmi3/``
subfolder), the time from the start of ``fmpy.extract`` into a new folder to the end of
exitInitializationMode: extraction, reading the model description, loading the binary,
instantiate, setupExperiment (FMI 2), enter/exit initialization mode. Each repetition runs in a
fresh Python subprocess, so that nothing (shared library, imported module, page cache aside) is
reused in-process; importing fmpy is done before the clock starts and is not counted.

Run: ``python benchmarks/bench_instantiate.py [--fmus build/fmus] [--repeat 3]``. Prints a
Markdown table (min and median over the repetitions, in ms); the numbers go into
docs/benchmarks.md.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: run in a fresh interpreter per FMU and repetition; prints one JSON line of phase times (s)
CHILD = r"""
import json, shutil, sys, tempfile, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

path = sys.argv[1]
t0 = time.perf_counter()
d = tempfile.mkdtemp(prefix="bench-fmu-")
extract(path, unzipdir=d)
t1 = time.perf_counter()
md = read_model_description(d, validate=False)
t2 = time.perf_counter()
cls = FMU3Slave if md.fmiVersion.startswith("3") else FMU2Slave
s = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
s.instantiate()
t3 = time.perf_counter()
if cls is FMU2Slave:
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
else:
    s.enterInitializationMode(startTime=0.0)
s.exitInitializationMode()
t4 = time.perf_counter()
s.terminate()
s.freeInstance()
print(json.dumps({"extract": t1 - t0, "describe": t2 - t1, "instantiate": t3 - t2, "initialize": t4 - t3,
                  "total": t4 - t0, "fmi": md.fmiVersion}), flush=True)
shutil.rmtree(d, ignore_errors=True)
"""


def kind(path):
    """``pythonfmu`` (ships a Python slave) or ``native``."""
    with zipfile.ZipFile(path) as z:
        return "pythonfmu" if "resources/slavemodule.txt" in z.namelist() else "native"


def measure(path, repeat, python, cwd):
    runs, error = [], None
    for _ in range(repeat):
        p = subprocess.run([python, "-c", CHILD, str(path)], capture_output=True, text=True, cwd=cwd)
        line = next((ln for ln in reversed(p.stdout.splitlines()) if ln.startswith("{")), None)
        if p.returncode != 0 or line is None:
            error = f"exit {p.returncode}: {(p.stderr or p.stdout).strip()[-2000:]}"
            if line is None:
                continue
        runs.append(json.loads(line))
    return runs, error


def measure_all(fmus, repeat, python):
    """``(rows, errors)``: per FMU ``(name, kind, runs or None)``, and ``(name, message)`` per failure."""
    rows, errors = [], []
    with tempfile.TemporaryDirectory() as cwd:  # neutral working directory, as a tool's
        for path in fmus:
            runs, error = measure(path.resolve(), repeat, python, cwd)
            name = f"{path.stem} (FMI 3)" if path.parent.name == "fmi3" else path.stem
            if error:
                errors.append((name, error))
            rows.append((name, kind(path), runs or None))
            if runs:
                total = [r["total"] * 1e3 for r in runs]
                print(f"{name}: {' '.join(f'{t:.1f}' for t in total)} ms", file=sys.stderr)
    return rows, errors


def print_table(rows):
    """The Markdown table of ``rows`` (as :func:`measure_all`)."""
    print(
        "| FMU | kind | extraction + instantiation, min (ms) | median (ms) "
        "| median: extract / read model description / load + instantiate / initialize (ms) |"
    )
    print("|---|---|---|---|---|")
    for name, k, runs in rows:
        if runs is None:
            print(f"| {name} | {k} | failed | failed | |")
            continue
        total = [r["total"] * 1e3 for r in runs]
        part = {
            key: statistics.median(r[key] * 1e3 for r in runs)
            for key in ("extract", "describe", "instantiate", "initialize")
        }
        print(
            f"| {name} | {k} | {min(total):.1f} | {statistics.median(total):.1f} "
            f"| {part['extract']:.1f} / {part['describe']:.1f} / {part['instantiate']:.1f} / {part['initialize']:.1f} |"
        )


def print_targets(rows, errors):
    """Whether every FMU loads in under 2 s and the plant in under 50 ms; the failures."""
    worst = max((max(r["total"] for r in runs) for _, _, runs in rows if runs), default=0.0)
    plant = [
        statistics.median(r["total"] for r in runs) for n, _, runs in rows if runs and n.startswith("BallbotPlant")
    ]
    print(
        f"\ntargets: every FMU < 2 s: {'met' if worst < 2 and not errors else 'NOT met'} (slowest run "
        f"{worst * 1e3:.0f} ms); plant < 50 ms: "
        f"{'met' if plant and max(plant) < 0.05 else 'NOT met'} "
        f"(median {', '.join(f'{p * 1e3:.1f}' for p in plant)} ms)"
    )
    for name, error in errors:
        print(f"\nFAILED {name}: {error}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--fmus", type=Path, default=ROOT / "build" / "fmus", help="FMU folder (its fmi3/ subfolder is included)"
    )
    ap.add_argument("--repeat", type=int, default=3, help="fresh subprocesses per FMU")
    ap.add_argument("--python", default=sys.executable, help="interpreter of the subprocesses")
    args = ap.parse_args()
    fmus = sorted(args.fmus.glob("*.fmu")) + sorted((args.fmus / "fmi3").glob("*.fmu"))
    if not fmus:
        sys.exit(f"no .fmu in {args.fmus}")
    rows, errors = measure_all(fmus, args.repeat, args.python)
    print(
        f"{args.repeat} fresh subprocesses per FMU; times from fmpy.extract into a new folder to "
        f"exitInitializationMode done (ms)\n"
    )
    print_table(rows)
    print_targets(rows, errors)


if __name__ == "__main__":
    main()
