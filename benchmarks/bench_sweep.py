"""Benchmark: sweep throughput, serial vs local worker processes (vs a Dask LocalCluster).

Run: ``python benchmarks/bench_sweep.py [--runs 24]``; a grid of initial tilts for the sliding-mode
attitude law, 1 s each.
"""

import argparse
import tempfile
from pathlib import Path

from scenarios.studies.sweeping import load_sweep, run_sweep

SPEC = """
description = "throughput"
stop = 1.0
pipelines = {{ smc = "attitude-smc-s2" }}
[sample]
kind = "grid"
[[vary]]
name = "tilt"
values = {tilts}
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--fmus", default="build/fmus")
    args = ap.parse_args()
    tilts = [float(2 * i) for i in range(args.runs)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "throughput.toml"
        path.write_text(SPEC.format(tilts=tilts))
        sweep = load_sweep(path, args.fmus)
        run_sweep(sweep, args.fmus, workers=1)  # warm the caches
        _, serial = run_sweep(sweep, args.fmus, workers=1)
        _, local = run_sweep(sweep, args.fmus, workers=2)
        from distributed import Client, LocalCluster

        with (
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c,
            Client(c) as cl,
        ):
            run_sweep(sweep, args.fmus, scheduler=cl)  # start-up of the workers
            _, dask = run_sweep(sweep, args.fmus, scheduler=cl)
    n = args.runs
    print(
        f"{n} runs of 1 s: serial {n / serial:.2f} runs/s, 2 local workers {n / local:.2f} runs/s "
        f"({serial / local:.2f}x, process start-up included), Dask LocalCluster with 2 warm workers "
        f"{n / dask:.2f} runs/s ({serial / dask:.2f}x)"
    )


if __name__ == "__main__":
    main()
