"""Sweeps: one or more scenarios (pipelines) over a grid or a random sample of overrides.

A sweep spec (TOML, validated before anything runs) names the pipelines, the overrides and how
to sample them; ``ballbot sweep SPEC`` runs every (pipeline, sample) pair serially, on local
worker processes (default: one per core) or on a Dask cluster (``--scheduler ADDRESS``), and
writes ``results/sweeps/NAME.csv`` (one row per run: overrides, status, error, metrics), a JSON
summary and figures. Every run is independent and reproducible from its overrides (noise seeds
included), so the result does not depend on where it ran; a failing or diverging run is a row
with its status and message, never dropped.

Spec::

    description = "..."
    stop = 3.0                                   # optional: shorter horizon than the scenarios'
    pipelines = { smc-s2 = "attitude-smc-s2", lqr = "combo-perfect-lqr" }
    success = { metric = "min_b3z", min = 0.0 }   # or a list of such; plus: the run did not fail
    [sample]
    kind = "grid"                                # or "random" with n and seed
    [[vary]]                                     # initial tilt (deg) and its direction (deg):
    name = "tilt"                                #   R_b(0) = exp(tilt (cos d, sin d, 0))
    values = [0, 10, 20]
    [[vary]]
    name = "direction"
    values = [0, 90]
    [[vary]]
    target = "plant.tau_max"                     # any parameter or constant input
    values = [0.0, 5.0]                          # grid values, or for random sampling:
    # dist = "uniform", spread = 0.3             #   base x U(1 - spread, 1 + spread)
    # dist = "normal", spread = 0.1              #   base x N(1, spread)
    # dist = "seed"                              #   a different integer per run
    # targets = ["plant.j_b[1]", "plant.j_b[2]"] # several variables, one factor (dist only)

Every pipeline runs the same samples: the base of a random factor is the value in the *first*
pipeline's scenario, and the drawn value is set in every pipeline, so all pipelines meet the
same drawn robots (a pipeline whose scenario has a different value gets the drawn one).
"""

from __future__ import annotations

import contextlib
import copy
import csv
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from scenarios.engine.master import STOP
from scenarios.format.metrics import metric_unit, within
from scenarios.format.scenario import SCENARIO_DIR, ScenarioError, load_scenario, read_table

__all__ = ["load_sweep", "run_sweep", "Sweep", "SWEEP_DIR"]

SWEEP_DIR = SCENARIO_DIR / "sweeps"
SPECIAL = ("tilt", "direction")
#: statuses of runs that ended without an outcome: their worker died, they timed out or raised
#: outside the master; they say nothing about the controller and are counted apart
NO_OUTCOME = ("failed", "exception")


@dataclass
class Sweep:
    name: str
    path: Path
    description: str
    pipelines: dict  # label -> scenario path
    stop: float | None
    samples: list  # list of {key: value}; keys: "tilt", "direction" or "comp.var"
    success: list  # conditions {metric, min, max} a successful run meets
    units: dict = field(default_factory=dict)  # metric -> unit, from the pipelines' scenarios


def _err(path, key, msg):
    return ScenarioError(f"{path}: [{key}] {msg}")


def load_sweep(path, fmu_dir):
    """Read and validate a sweep spec; every pipeline and target is checked against the FMUs."""
    path = Path(path)
    return sweep_from_data(path, read_table(path, SWEEP_KEYS), fmu_dir)


SWEEP_KEYS = ("description", "stop", "pipelines", "success", "sample", "vary")


def sweep_from_data(path, data, fmu_dir):
    """The validated :class:`Sweep` of the spec ``data`` (the keys of :data:`SWEEP_KEYS`) read
    from ``path`` (named in the errors)."""
    scenarios = _pipelines(path, data.get("pipelines"), fmu_dir)
    stop = _sweep_stop(path, data.get("stop"), scenarios)
    sample = data.get("sample", {"kind": "grid"})
    if not isinstance(sample, dict) or set(sample) - {"kind", "n", "seed"}:
        bad = sorted(set(sample) - {"kind", "n", "seed"}) if isinstance(sample, dict) else [repr(sample)]
        raise _err(path, f"sample.{bad[0]}", "[sample] takes kind, n and seed")
    kind = sample.get("kind", "grid")
    if kind not in ("grid", "random"):
        raise _err(path, "sample.kind", f"kind must be grid or random, got {kind!r}")
    if not data.get("vary"):
        raise _err(path, "vary", "a sweep needs at least one [[vary]] entry")
    vary = [_vary(path, i, v, kind, scenarios) for i, v in enumerate(data["vary"])]
    samples = _grid(vary) if kind == "grid" else _random(path, sample, vary, next(iter(scenarios.values())))
    success = _success(path, data.get("success", {"metric": "min_b3z", "min": 0.0}), scenarios)
    units = {"tilt": "deg", "direction": "deg"}
    for sc in scenarios.values():
        units.update({m: metric_unit(spec, sc.unit) for m, spec in sc.metrics.items()})
    return Sweep(
        path.stem,
        path,
        data.get("description", ""),
        {k: sc.path for k, sc in scenarios.items()},
        stop,
        samples,
        success,
        units,
    )


def _pipelines(path, pipes, fmu_dir):
    """``{label: validated scenario}`` of ``pipelines = { label = "scenario" }``."""
    if not isinstance(pipes, dict) or not pipes:
        raise _err(path, "pipelines", 'a sweep needs pipelines = { label = "scenario", ... }')
    scenarios = {}
    for label, name in pipes.items():
        p = SCENARIO_DIR / f"{name}.toml"
        if not p.is_file():
            raise _err(path, f"pipelines.{label}", f"unknown scenario '{name}'")
        scenarios[label] = load_scenario(p, fmu_dir)
    return scenarios


def _sweep_stop(path, stop, scenarios):
    """The sweep's stop time (s) or None; at least one step of every pipeline."""
    if stop is None:
        return None
    if not (isinstance(stop, (int, float)) and math.isfinite(stop) and stop > 0):
        raise _err(path, "stop", f"stop must be a positive number, got {stop!r}")
    for label, sc in scenarios.items():
        if round(stop / sc.step) < 1:
            raise _err(path, "stop", f"stop = {stop} is shorter than one step ({sc.step} s) of pipeline '{label}'")
    return float(stop)


def _vary(path, i, spec, kind, scenarios):
    """One checked ``[[vary]]`` entry, as a new dict with ``key`` and ``targets`` filled in."""
    v = dict(spec)
    if "targets" in v:  # several variables scaled by one factor
        if not (isinstance(v["targets"], list) and v["targets"] and v.get("dist") in ("uniform", "normal")):
            raise _err(path, f"vary[{i}].targets", "targets = [...] takes dist = uniform or normal")
        v["target"] = v["targets"][0]
    v["key"] = v.get("name") or v.get("target")
    if v["key"] is None or (v.get("name") and v["name"] not in SPECIAL):
        raise _err(path, f"vary[{i}]", f'give target = "comp.var" or name = one of {", ".join(SPECIAL)}')
    v.setdefault("targets", [v["target"]] if "target" in v else [])
    variables = [_target_variable(path, i, target, scenarios) for target in v["targets"]]
    if kind == "grid" and not (isinstance(v.get("values"), list) and v["values"]):
        raise _err(path, f"vary[{i}].values", "a grid needs a non-empty list of values")
    if kind == "random" and "values" not in v and v.get("dist") not in ("uniform", "normal", "seed"):
        raise _err(path, f"vary[{i}].dist", "random sampling needs values or dist = uniform, normal or seed")
    if v.get("dist") in ("uniform", "normal") and "values" not in v:
        if not v["targets"]:
            raise _err(
                path, f"vary[{i}].dist", f'dist = {v["dist"]} scales a target\'s value: give target = "comp.var"'
            )
        _check_spread(path, i, v)
    _check_values(path, i, v, variables)
    return v


def _target_variable(path, i, target, scenarios):
    """The model variable ``comp.var`` of every pipeline (each must have it as a parameter or input)."""
    comp, _, var = target.partition(".")
    found = []
    for label, sc in scenarios.items():
        if comp not in sc.components or var not in sc.components[comp].variables:
            raise _err(path, f"vary[{i}].target", f"pipeline '{label}' has no '{target}'")
        if sc.components[comp].variables[var].causality not in ("parameter", "input"):
            raise _err(path, f"vary[{i}].target", f"'{target}' is not a parameter or input")
        found.append(sc.components[comp].variables[var])
    return found


def _check_spread(path, i, v):
    spread, upper = v.get("spread"), (1 if v["dist"] == "uniform" else math.inf)
    if not (
        isinstance(spread, (int, float))
        and not isinstance(spread, bool)
        and math.isfinite(spread)
        and 0 < spread < upper
    ):
        raise _err(path, f"vary[{i}].spread", f"dist = {v['dist']} needs a spread in (0, {upper:g}), got {spread!r}")


def _check_values(path, i, v, variables):
    """Grid or pool values: finite numbers for tilt, direction and Real/Integer targets."""
    values = v.get("values", [])
    if not isinstance(values, list):
        raise _err(path, f"vary[{i}].values", f"values is a list, got {values!r}")
    numeric_target = v["key"] in SPECIAL or any(var.type in ("Real", "Integer") for group in variables for var in group)
    integer = any(var.type == "Integer" for group in variables for var in group)
    for x in values:
        numeric = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
        if numeric_target and not numeric:
            raise _err(path, f"vary[{i}].values", f"'{v['key']}' takes finite numbers, got {x!r}")
        if numeric_target and integer and x != int(x):
            raise _err(path, f"vary[{i}].values", f"'{v['key']}' is an Integer, got {x!r}")


def _grid(vary):
    """Every combination of the grid values, in the order of the ``[[vary]]`` entries."""
    keys = [v["key"] for v in vary]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v["values"] for v in vary))]


def _random(path, sample, vary, first):
    """``n`` random draws (seeded): a pool value, a noise seed, or a factor on the base values of
    the first pipeline's scenario."""
    n, seed = sample.get("n"), sample.get("seed", 0)
    if not isinstance(n, int) or n < 1:
        raise _err(path, "sample.n", f"random sampling needs n >= 1, got {n!r}")
    rng = np.random.default_rng(seed)
    samples = []
    for k in range(n):
        s = {}
        for v in vary:
            if "values" in v:
                s[v["key"]] = v["values"][int(rng.integers(len(v["values"])))]
            elif v["dist"] == "seed":
                s[v["key"]] = int(seed * 100003 + k)
            else:
                f = (
                    rng.uniform(1 - v["spread"], 1 + v["spread"])
                    if v["dist"] == "uniform"
                    else rng.normal(1, v["spread"])
                )
                for target in v["targets"]:
                    comp, _, var = target.partition(".")
                    base = first.components[comp].parameters.get(var, first.components[comp].variables[var].start)
                    s[target] = float(base) * float(f)
        samples.append(s)
    return samples


def _success(path, success, scenarios):
    """The success conditions ``[{metric, min, max}]``; every pipeline has each metric."""
    success = success if isinstance(success, list) else [success]
    for cond in success:
        if not isinstance(cond, dict) or "metric" not in cond or not ({"min", "max"} & set(cond)):
            raise _err(path, "success", 'each success condition is { metric = "...", min = ..., max = ... }')
        for label, sc in scenarios.items():
            if cond["metric"] not in sc.metrics:
                raise _err(path, "success.metric", f"pipeline '{label}' has no metric '{cond['metric']}'")
    return success


@cache
def _scenario(path, fmu_dir):
    return load_scenario(Path(path), fmu_dir)


def run_one(task):
    """One run (in any process): ``(scenario path, fmu dir, overrides, stop)`` -> row dict."""
    from plant.so3 import euler_from_rotation, exp_so3
    from scenarios.engine.master import run
    from scenarios.outputs.results import evaluate

    path, fmu_dir, overrides, stop = task
    sc = copy.deepcopy(_scenario(str(path), str(fmu_dir)))
    if stop is not None:
        sc.stop = sc.start + round((stop) / sc.step) * sc.step
    plant = sc.components["plant"] if "plant" in sc.components else None
    try:
        if "tilt" in overrides:
            d = math.radians(overrides.get("direction", 0.0))
            R = exp_so3(math.radians(overrides["tilt"]) * np.array([math.cos(d), math.sin(d), 0.0]))
            for i, a in enumerate(euler_from_rotation(R)):
                plant.parameters[f"theta0[{i + 1}]"] = float(a)
        for key, value in overrides.items():
            if key in SPECIAL:
                continue
            comp, _, var = key.partition(".")
            target = sc.components[comp]
            (target.inputs if var in target.inputs else target.parameters)[var] = value
        res = run(sc)
        values, _ = evaluate(res)
        return {"status": res.status, "message": res.message, **values}
    except Exception as e:  # a broken run is a row, never a lost sweep
        return {"status": "exception", "message": f"{type(e).__name__}: {e}"}


def run_sweep(sweep, fmu_dir, workers=None, scheduler=None, progress=False, journal=None, timeout=None):
    """Run every (pipeline, sample); returns ``(rows, seconds)`` with rows in a fixed order.

    ``journal``: a JSON-lines file that gets one line per run as it finishes; the runs already in
    it are not run again (``ballbot sweep --resume``). ``timeout`` (s): a run that takes longer
    is stopped and recorded as failed. On local workers a worker that dies (killed, crashed) is
    recorded as the failed run it was doing ("worker died: signal 9") and replaced; the sweep
    goes on. SIGINT/SIGTERM (``scenarios.engine.master.request_stop``) end the sweep after the runs in
    progress are stopped; the journal keeps every finished run.
    """
    tasks = [
        (label, k, (str(path), str(fmu_dir), s, sweep.stop))
        for label, path in sweep.pipelines.items()
        for k, s in enumerate(sweep.samples)
    ]
    done = _read_journal(journal, tasks)
    todo = [i for i in range(len(tasks)) if i not in done]
    t0 = time.perf_counter()
    args = [t for _, _, t in tasks]
    if scheduler is not None:
        results = _dask(scheduler, args, todo)
    elif workers == 1 and timeout is None:
        results = ((i, run_one(args[i])) for i in todo)
    else:
        results = _local_pool(args, todo, workers or os.cpu_count(), timeout)
    outs = {**done, **_collect(results, tasks, len(todo), journal, progress, t0)}
    if len(outs) < len(tasks):
        raise SweepInterrupted(
            f"sweep {sweep.name} interrupted after {len(outs)} of {len(tasks)} runs"
            + (f"; 'ballbot sweep {sweep.name} --resume' runs the other {len(tasks) - len(outs)}" if journal else "")
        )
    seconds = time.perf_counter() - t0
    rows = []
    for i, (label, k, (_, _, s, _)) in enumerate(tasks):
        out = outs[i]
        ok = out["status"] in ("ok", "stopped") and all(within(out.get(c["metric"]), c) for c in sweep.success)
        rows.append({"pipeline": label, "run": k, **s, **out, "success": ok})
    return rows, seconds


def _collect(results, tasks, n_todo, journal, progress, t0):
    """``{task index: row}`` of the runs as they finish, each appended to the journal at once;
    stops early after SIGINT/SIGTERM (scenarios.engine.master.STOP)."""
    outs = {}
    with open(journal, "a") if journal else contextlib.nullcontext() as log:
        for n, (i, out) in enumerate(results, start=1):
            outs[i] = out
            if log:
                label, k, (_, _, overrides, _) = tasks[i]
                entry = {"pipeline": label, "run": k, "overrides": overrides, "out": out}
                log.write(json.dumps(entry, default=_json_default) + "\n")
                log.flush()
            if progress and (n % max(1, n_todo // 10) == 0 or n == n_todo):
                print(f"  {n}/{n_todo} runs, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
            if STOP[0]:
                break
    return outs


class SweepInterrupted(Exception):
    """The sweep was stopped by a signal before every run finished (the journal keeps the rest)."""


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"cannot write {type(x).__name__} to the sweep journal")


def _read_journal(journal, tasks):
    """``{task index: out}`` of the runs a journal already holds (none if it does not exist)."""
    if not journal or not Path(journal).exists():
        return {}
    index = {(label, k): i for i, (label, k, _) in enumerate(tasks)}
    done = {}
    for line in Path(journal).read_text().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:  # a line cut by an interrupt: that run runs again
            continue
        key = (entry.get("pipeline"), entry.get("run"))
        i = index.get(key)
        same = i is not None and json.dumps(
            entry.get("overrides"), sort_keys=True, default=_json_default
        ) == json.dumps(tasks[i][2][2], sort_keys=True, default=_json_default)
        if same and isinstance(entry.get("out"), dict):  # a run of an edited spec runs again
            done[i] = entry["out"]
    return done


def _dask(scheduler, args, todo):
    from distributed import Client, as_completed

    client = scheduler if hasattr(scheduler, "map") else Client(scheduler)
    futures = {client.submit(run_one, args[i], pure=False): i for i in todo}
    for future in as_completed(futures):
        yield futures[future], future.result()


def _worker(conn):
    """A sweep worker process: runs tasks from ``conn`` until it receives None."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    from scenarios.engine.master import run  # noqa: F401  (imported before "ready": start-up is not run time)

    conn.send("ready")
    while True:
        task = conn.recv()
        if task is None:
            return
        i, arg = task
        conn.send((i, run_one(arg)))


def _local_pool(args, todo, workers, timeout):
    """Yield ``(index, out)`` for every task in ``todo`` from ``workers`` spawned processes;
    a dead worker's run and a run past ``timeout`` become failed rows, and the worker is replaced."""
    import multiprocessing
    from collections import deque
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    pending, busy = deque(todo), {}  # connection -> [process, task index, start time]

    def start():
        parent, child = ctx.Pipe()
        p = ctx.Process(target=_worker, args=(child,), daemon=True)
        p.start()
        child.close()
        busy[parent] = [p, None, 0.0]  # fed once it says "ready"

    def feed(conn):
        if pending and not STOP[0]:
            i = pending.popleft()
            conn.send((i, args[i]))
            busy[conn][1:] = [i, time.monotonic()]
        else:
            conn.send(None)
            busy[conn][0].join(timeout=10)
            del busy[conn]

    def replace(conn, message):
        """Stop the worker behind ``conn``, start another; the failed row of its run, if any."""
        p, i, _ = busy.pop(conn)
        p.kill()
        p.join()
        conn.close()
        if pending and not STOP[0]:
            start()
        return [] if i is None else [(i, {"status": "failed", "message": message})]

    try:
        for _ in range(min(workers, len(pending))):
            start()
        while busy:
            if STOP[0]:
                return
            ready = wait(list(busy) + [v[0].sentinel for v in busy.values()], timeout=0.2)
            for conn in list(busy):
                p, i, t_start = busy[conn]
                if conn.poll():
                    try:
                        message = conn.recv()
                    except (EOFError, OSError):
                        p.join()
                        code = p.exitcode
                        yield from replace(
                            conn, f"worker died: {f'signal {-code}' if code and code < 0 else f'exit code {code}'}"
                        )
                        continue
                    if message != "ready":
                        yield message
                    feed(conn)
                elif p.sentinel in ready or not p.is_alive():
                    p.join()
                    code = p.exitcode
                    why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                    yield from replace(conn, f"worker died: {why}")
                elif timeout is not None and i is not None and time.monotonic() - t_start > timeout:
                    yield from replace(conn, f"timeout: the run took longer than {timeout:g} s")
    finally:
        for p, _, _ in list(busy.values()):
            p.kill()
            p.join()


def write_sweep(sweep, rows, seconds, out_dir, workers_label):
    """CSV of every run, JSON summary, figures (region of attraction or distributions)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / f"{sweep.name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)
    summary = summarize(sweep, rows, seconds, workers_label)
    if "region_of_attraction" in summary:
        figures = [_roa_figure(sweep, summary["region_of_attraction"], summary[CUT], out)]
    else:
        figures = [_distribution_figure(sweep, [r for r in rows if r["status"] not in NO_OUTCOME], out)]
    (out / f"{sweep.name}.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary, figures


CUT = "region_of_attraction_cut_by_runs_without_outcome"


def summarize(sweep, rows, seconds, workers_label):
    """The JSON summary of a sweep: success rates, runs without outcome, failed runs, the region of
    attraction (when it varies tilt) and the metric statistics per pipeline."""
    judged = [r for r in rows if r["status"] not in NO_OUTCOME]
    failed = [r for r in rows if r["status"] not in ("ok", "stopped")]
    summary = {
        "sweep": sweep.name,
        "description": sweep.description,
        "runs": len(rows),
        "seconds": seconds,
        "runs_per_second": len(rows) / seconds if seconds > 0 else None,
        "executor": workers_label,
        "success_rate": {p: _rate([r["success"] for r in judged if r["pipeline"] == p]) for p in sweep.pipelines},
        "runs_without_outcome": len(rows) - len(judged),
        "units": sweep.units,
        "failed_runs": [{k: r[k] for k in ("pipeline", "run", "status", "message")} for r in failed],
    }
    if any("tilt" in r for r in rows):
        summary["region_of_attraction"], summary[CUT] = region_of_attraction(rows, sweep)
    summary["metrics"] = {p: _metric_stats([r for r in rows if r["pipeline"] == p]) for p in sweep.pipelines}
    return summary


def _metric_stats(rows):
    """``{metric: statistics}`` of one pipeline's runs that ended normally (ok or stopped)."""
    names = sorted(
        {k for r in rows for k, v in r.items() if isinstance(v, float) and "." not in k and k not in SPECIAL}
    )
    ended = [r for r in rows if r["status"] in ("ok", "stopped")]
    return {k: _stats([r[k] for r in ended if isinstance(r.get(k), float)]) for k in names}


def _rate(successes):
    """Fraction of successes, None without runs (every run of the pipeline had no outcome)."""
    return float(np.mean(successes)) if successes else None


def _stats(values):
    v = np.array([x for x in values if math.isfinite(x)])
    if not v.size:
        return None
    return {
        "mean": float(v.mean()),
        "p05": float(np.percentile(v, 5)),
        "p50": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "n": int(v.size),
    }


def _distribution_figure(sweep, rows, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pipes = list(sweep.pipelines)
    names = [m for m in ("min_b3z", "max_tilt", "effort") if any(m in r for r in rows)]
    fig, axes = plt.subplots(1, 1 + len(names), figsize=(4 + 4 * len(names), 4), squeeze=False)
    ax = axes[0, 0]
    rates = [_rate([r["success"] for r in rows if r["pipeline"] == p]) for p in pipes]
    rates = [np.nan if x is None else 100 * x for x in rates]  # no bar for a pipeline without outcomes
    ax.bar(range(len(pipes)), rates, color=[f"C{i}" for i in range(len(pipes))])
    ax.set_xticks(range(len(pipes)), pipes, rotation=20, fontsize=8)
    ax.set_xlabel("pipeline")
    ax.set_ylabel("success rate [%]")
    for ax, m in zip(axes[0, 1:], names, strict=False):
        for i, p in enumerate(pipes):
            v = [r[m] for r in rows if r["pipeline"] == p and isinstance(r.get(m), float) and math.isfinite(r[m])]
            if v:
                ax.hist(v, bins=25, alpha=0.5, color=f"C{i}", label=p)
        ax.set_xlabel(f"{m} [{sweep.units.get(m, '1')}]")
        ax.set_ylabel("runs [count]")
        ax.legend(fontsize=7)
    fig.suptitle(f"{sweep.name}: success rate and metric distributions", fontsize=10)
    fig.tight_layout()
    path = out / f"{sweep.name}-distributions.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def region_of_attraction(rows, sweep):
    """Largest tilt recovered from, with every smaller tilt, per pipeline and direction.

    Returns ``(roa, cut)``: ``roa[key][direction]`` is that tilt (deg), ``key`` the pipeline plus
    the other varied values. A run without an outcome (status in ``NO_OUTCOME``) cannot decide
    the boundary: where one comes before the first tilt that was not recovered, the walk stops
    there and ``cut[key][direction]`` holds that run's tilt and message, so the value is a lower
    bound, not the region's edge.
    """
    groups = {}
    extra = [k for k in rows[0] if "." in k]  # other varied parameters split the maps
    for r in rows:
        key = r["pipeline"] + "".join(f" {k}={r[k]}" for k in extra)
        groups.setdefault(key, {}).setdefault(float(r.get("direction", 0.0)), []).append(r)
    roa, cut = {}, {}
    for key, by_dir in groups.items():
        roa[key] = {}
        for d, runs in sorted(by_dir.items()):
            best = 0.0
            for r in sorted(runs, key=lambda r: float(r["tilt"])):
                if r.get("status") in NO_OUTCOME:
                    cut.setdefault(key, {})[d] = {"tilt": float(r["tilt"]), "message": r.get("message", "")}
                    break
                if not r["success"]:
                    break
                best = float(r["tilt"])
            roa[key][d] = best
    return roa, cut


def _roa_figure(sweep, roa, cut, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(111, projection="polar")
    for e, (key, by_dir) in enumerate(roa.items()):
        d = np.radians(list(by_dir) + [list(by_dir)[0]])
        t = list(by_dir.values()) + [list(by_dir.values())[0]]
        ax.plot(d, t, color=f"C{e % 10}", ls="-" if e < 10 else "--", label=key)
        if key in cut:  # lower bounds only: a run without an outcome stopped the walk
            ax.plot(
                np.radians(list(cut[key])),
                [by_dir[c] for c in cut[key]],
                "x",
                color=f"C{e % 10}",
                ms=9,
                label=f"{key}: cut by a run without outcome",
            )
    ax.set_xlabel("tilt direction [deg]")
    ax.set_ylabel("largest recoverable tilt [deg]", labelpad=28)
    ax.set_title(f"{sweep.name}: largest recoverable tilt by tilt direction", fontsize=10)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(1.0, 0.0))
    fig.tight_layout()
    path = out / f"{sweep.name}-roa.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
