r"""Automatic gain tuning over the sweep machinery (thesis 8-1, recommendation 4): ``ballbot tune SPEC``.

A tune spec (TOML, in ``scenarios/catalogue/tune/`` or any path) names a scenario, the gains to search with
their bounds, an objective and constraints over a set of Monte Carlo draws, which it describes
like a sweep spec (``[sample]``, ``[[vary]]``: scenarios.studies.sweeping)::

    description = "..."
    scenario = "station-smc-s2"
    stop = 10.0                          # optional: a shorter horizon than the scenario's
    trials = 60                          # completed trials, the scenario's own gains first
    seed = 2026                          # same seed, same trials
    startup_trials = 10                  # random trials before TPE models the history
    holdout = { n = 200, seed = 7 }      # the check of the best gains on other draws
    objective = { settling = 1.0, effort = 1.0 }   # weights of mean metrics
    constraints = [{ metric = "min_b3z", min = 0.5 }]  # every draw must meet each
    [[gains]]
    target = "ctrl.k"
    low = 5.0
    high = 100.0
    log = true                           # sampled on a log scale
    [sample]
    kind = "random"
    n = 50
    seed = 2026
    [[vary]]
    ...

Trial 0 runs the scenario's own gains: it is the baseline. A trial's value is

.. math:: J = \sum_m w_m \, \bar m / \bar m_0,

the weighted sum of each objective metric's mean over the draws relative to the baseline's, and
it is feasible when every draw ran to its end and met every constraint (optuna's constraint:
the number of draws that did not). The optimiser is optuna's TPE sampler with those constraints.
The study lives in an SQLite file (``results/tune/NAME.db``) that survives a crash:
``--resume`` continues it, marks a trial cut by a crash or a kill as failed and proposes it again.
Each proposal comes from a sampler seeded by ``seed`` and the number of completed trials (a numpy
``SeedSequence``), so a proposal depends only on the completed history: an interrupted and
resumed study makes the same trials as an uninterrupted one.

Outputs in ``results/tune/``: ``NAME.csv`` (every trial: gains, value, metric means, failed
draws), ``NAME-convergence.png``, ``NAME.toml`` (the best gains as a parameter-set file a
scenario names: ``parameter_set = "path/NAME.toml"``), ``NAME.json`` (baseline, best, held-out
check) and ``NAME.md`` (the table of docs/sweeps.md).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from scenarios.engine.master import STOP
from scenarios.format.scenario import SCENARIO_DIR, ScenarioError, read_table, read_text, spec_file
from scenarios.studies.sweeping import SweepInterrupted, _scenario, run_sweep, sweep_from_data

__all__ = ["tune", "load_tune", "load_tune_spec", "TuneSpec", "TuneResult", "TUNE_DIR"]

TUNE_DIR = SCENARIO_DIR / "tune"
KEYS = ("description", "scenario", "stop", "trials", "seed", "startup_trials", "holdout", "objective")
KEYS += ("constraints", "gains", "sample", "vary")
#: the label of the tuned scenario as the one pipeline of the draws' sweep
LABEL = "tune"


@dataclass
class Gain:
    """One searched parameter ``target`` in ``[low, high]`` (``log``: log-uniform) and its value in the scenario."""

    target: str
    low: float
    high: float
    log: bool
    baseline: float


@dataclass
class TuneSpec:
    name: str
    path: Path
    description: str
    scenario: str
    trials: int
    seed: int
    startup_trials: int
    gains: list  # of Gain
    objective: dict  # metric -> weight
    draws: object  # the sweep of the draws (scenarios.studies.sweeping.Sweep), success = the constraints
    holdout: object  # the sweep of the held-out draws

    def baseline_gains(self):
        """``{target: value}`` of the scenario's own gains: trial 0."""
        return {g.target: g.baseline for g in self.gains}

    def digest(self, fmu_dir):
        """What makes a study: a resumed study must come from the same spec file, scenario file,
        parameter-set files, draws and FMUs."""
        sc = _scenario(str(self.draws.pipelines[LABEL]), str(fmu_dir))
        h = hashlib.sha256(read_text(self.path).encode())
        named = [f for c in sc.components.values() for f in c.parameter_files]
        for f in [sc.path, *named, *sorted({c.fmu for c in sc.components.values()})]:
            h.update(Path(f).read_bytes())
        h.update(json.dumps([self.draws.samples, self.holdout.samples], sort_keys=True, default=float).encode())
        return h.hexdigest()[:16]


def _err(path, key, msg):
    return ScenarioError(f"{path}: [{key}] {msg}")


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _count(path, key, x, least):
    if not (isinstance(x, int) and not isinstance(x, bool) and x >= least):
        raise _err(path, key, f"{key} must be an integer >= {least}, got {x!r}")
    return x


def load_tune(path, fmu_dir):
    """Read and validate a tune spec: scenario, gains, objective, constraints and draws are checked
    against the FMUs before anything runs; errors name the file and the key."""
    path = Path(path)
    data = read_table(path, KEYS)
    if not isinstance(data.get("scenario"), str):
        raise _err(path, "scenario", 'name the scenario to tune: scenario = "station-smc-s2"')
    trials = _count(path, "trials", data.get("trials"), 2)
    seed = _count(path, "seed", data.get("seed", 0), 0)
    startup = _count(path, "startup_trials", data.get("startup_trials", 10), 1)
    if "constraints" not in data:
        raise _err(
            path, "constraints", 'give constraints = [{ metric = "min_b3z", min = 0.5 }, ...]: what every draw meets'
        )
    common = {"description": data.get("description", ""), "pipelines": {LABEL: data["scenario"]}}
    common |= {"success": data["constraints"], "vary": data.get("vary")}
    common |= {"stop": data["stop"]} if "stop" in data else {}
    sample = data.get("sample")
    if not (isinstance(sample, dict) and sample.get("kind") == "random"):
        raise _err(path, "sample.kind", 'the draws are a random sample: [sample] kind = "random", n, seed')
    draws = _draws(path, data["scenario"], {**common, "sample": sample}, fmu_dir)
    sc = _scenario(str(draws.pipelines[LABEL]), str(fmu_dir))
    gains = [_gain(path, i, g, sc) for i, g in enumerate(_list(path, "gains", data.get("gains")))]
    targets = [g.target for g in gains]
    if len(set(targets)) < len(targets) or len({t.partition(".")[0] for t in targets}) > 1:
        raise _err(path, "gains", f"the gains are distinct parameters of one component, got {', '.join(targets)}")
    varied = {t for v in data["vary"] for t in v.get("targets", [v.get("target")])}
    for g in gains:
        if g.target in varied:
            raise _err(path, "gains", f"'{g.target}' is both a gain and a varied draw")
    objective = _objective(path, data.get("objective"), sc)
    hold = data.get("holdout")
    if not (isinstance(hold, dict) and set(hold) <= {"n", "seed"}):
        raise _err(path, "holdout", "give holdout = { n = N, seed = S }: the held-out draws")
    _count(path, "holdout.n", hold.get("n"), 1)
    if _count(path, "holdout.seed", hold.get("seed"), 0) == data["sample"].get("seed", 0):
        raise _err(path, "holdout.seed", "the held-out draws need a seed of their own (the sample's is the same)")
    holdout = _draws(path, data["scenario"], {**common, "sample": {"kind": "random", **hold}}, fmu_dir)
    return TuneSpec(
        path.stem, path, data.get("description", ""), data["scenario"], trials, seed, startup, gains, objective,
        draws, holdout,
    )  # fmt: skip


def _draws(path, scenario, data, fmu_dir):
    """The sweep of the draws, its errors in the tune spec's words (constraints, scenario)."""
    try:
        return sweep_from_data(path, data, fmu_dir)
    except ScenarioError as e:
        message = str(e).replace("[success", "[constraints").replace(f"[pipelines.{LABEL}]", "[scenario]")
        raise ScenarioError(message.replace(f"pipeline '{LABEL}'", f"scenario '{scenario}'")) from None


def _list(path, key, x):
    if not (isinstance(x, list) and x and all(isinstance(g, dict) for g in x)):
        raise _err(path, key, f"give at least one [[{key}]] table")
    return x


def _gain(path, i, g, sc):
    """One checked ``[[gains]]`` entry: a Real parameter of the scenario, bounds around its value."""
    key = f"gains[{i}]"
    unknown = set(g) - {"target", "low", "high", "log"}
    if unknown:
        raise _err(path, key, f"unknown key '{sorted(unknown)[0]}' (allowed: target, low, high, log)")
    target = g.get("target")
    comp, _, var = str(target).partition(".")
    if comp not in sc.components or var not in sc.components[comp].variables:
        raise _err(path, f"{key}.target", f"scenario '{sc.name}' has no '{target}'")
    v = sc.components[comp].variables[var]
    if v.causality != "parameter" or v.type != "Real":
        raise _err(path, f"{key}.target", f"'{target}' is not a Real parameter (a gain)")
    low, high, log = g.get("low"), g.get("high"), g.get("log", False)
    if not (_number(low) and _number(high) and low < high):
        raise _err(path, key, f"give finite bounds low < high, got low = {low!r}, high = {high!r}")
    if not isinstance(log, bool) or (log and low <= 0):
        raise _err(path, f"{key}.log", "log = true needs low > 0 (and log is true or false)")
    base = float(sc.components[comp].parameters.get(var, v.start))
    if not low <= base <= high:
        raise _err(path, key, f"the scenario's own {target} = {base:g} lies outside [{low:g}, {high:g}]")
    return Gain(target, float(low), float(high), log, base)


def _objective(path, objective, sc):
    if not (isinstance(objective, dict) and objective):
        raise _err(path, "objective", "give objective = { metric = weight, ... }")
    for m, w in objective.items():
        if m not in sc.metrics:
            raise _err(path, f"objective.{m}", f"scenario '{sc.name}' has no metric '{m}'")
        if not (_number(w) and w > 0):
            raise _err(path, f"objective.{m}", f"a weight is a positive number, got {w!r}")
    return {m: float(w) for m, w in objective.items()}


# ---------------------------------------------------------------- one trial: the draws with its gains


def evaluate_gains(spec, gains, fmu_dir, draws=None, workers=None, scheduler=None, timeout=None):
    """The rows of the draws (default: the tuning draws) run with ``gains`` ``{target: value}``."""
    draws = draws or spec.draws
    sweep = replace(draws, samples=[{**s, **gains} for s in draws.samples])
    rows, _ = run_sweep(sweep, fmu_dir, workers=workers, scheduler=scheduler, timeout=timeout)
    return rows


def statistics(spec, rows):
    """``{"balanced": k, "draws": n, metric: {"mean", "p95"}}`` of a trial's rows: the draws that
    ran to their end, met every constraint and have a finite value of every objective metric (a
    settling time is infinite if it never settles), and the mean and 95th percentile of each
    objective metric (inf where a draw has no finite value)."""
    finite = [all(math.isfinite(r.get(m, math.nan)) for m in spec.objective) for r in rows]
    out = {"balanced": int(sum(r["success"] and f for r, f in zip(rows, finite, strict=True))), "draws": len(rows)}
    for m in spec.objective:
        v = np.array([r.get(m, math.nan) for r in rows], dtype=float)
        ok = np.isfinite(v).all()
        out[m] = {"mean": float(v.mean()) if ok else math.inf, "p95": float(np.percentile(v, 95)) if ok else math.inf}
    return out


def value(spec, stats, baseline):
    r"""The trial's objective :math:`J = \sum_m w_m \bar m / \bar m_0` (inf without a finite mean)."""
    return float(sum(w * stats[m]["mean"] / baseline[m]["mean"] for m, w in spec.objective.items()))


# ---------------------------------------------------------------- the study


class TuneInterrupted(Exception):
    """SIGINT/SIGTERM during a trial: the study keeps every completed trial (``--resume``)."""


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _distributions(spec):
    optuna = _optuna()
    return {g.target: optuna.distributions.FloatDistribution(g.low, g.high, log=g.log) for g in spec.gains}


def open_study(spec, db, resume, fmu_dir):
    """The study in the SQLite file ``db``: new (an old file is removed) or, with ``resume``, the
    one there, which must come from the same spec; a trial left running by a crash or a kill is
    marked failed (it is proposed again)."""
    optuna = _optuna()
    db = Path(db)
    if not resume:
        db.unlink(missing_ok=True)
    elif not db.is_file():
        raise ScenarioError(f"--resume: no study {db} to continue (run 'ballbot tune {spec.name}' first)")
    storage = optuna.storages.RDBStorage(f"sqlite:///{db.resolve()}")
    study = optuna.create_study(study_name=spec.name, storage=storage, load_if_exists=resume, direction="minimize")
    if not resume:
        study.set_user_attr("spec", spec.digest(fmu_dir))
    elif study.user_attrs.get("spec") != spec.digest(fmu_dir):
        raise ScenarioError(
            f"--resume: the study in {db} was made from another version of {spec.path}, its scenario or its FMUs"
        )
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    return storage


def _complete(study):
    optuna = _optuna()
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def _ask(spec, storage, n):
    """The next trial, from the study loaded with a sampler seeded by ``seed`` and the number ``n``
    of completed trials; the first is the scenario's own gains (the baseline)."""
    optuna = _optuna()
    seed = int(np.random.SeedSequence([spec.seed, n]).generate_state(1)[0])  # unrelated streams for every n
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=spec.startup_trials)
    study = optuna.load_study(study_name=spec.name, storage=storage, sampler=sampler)
    waiting = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))
    if n == 0 and not waiting:  # the baseline, again if a kill or an error cut it
        study.enqueue_trial(spec.baseline_gains())
    return study, study.ask(_distributions(spec))


def run_study(spec, fmu_dir, storage, workers=None, scheduler=None, timeout=None, progress=False):
    """Run trials until ``spec.trials`` have completed; returns the study."""
    optuna = _optuna()
    t0 = time.perf_counter()
    while True:
        done = _complete(optuna.load_study(study_name=spec.name, storage=storage))
        if len(done) >= spec.trials:
            return optuna.load_study(study_name=spec.name, storage=storage)
        if STOP[0]:
            raise TuneInterrupted(f"tune {spec.name} stopped after {len(done)} complete trials")
        study, trial = _ask(spec, storage, len(done))
        try:
            rows = evaluate_gains(
                spec, dict(trial.params), fmu_dir, workers=workers, scheduler=scheduler, timeout=timeout
            )
        except SweepInterrupted as e:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            raise TuneInterrupted(f"tune {spec.name} interrupted in trial {trial.number}: {e}") from None
        stats = statistics(spec, rows)
        if not done:
            if trial.params != spec.baseline_gains():
                raise RuntimeError(f"tune {spec.name}: trial {trial.number} should be the baseline, got {trial.params}")
            _check_baseline(spec, study, trial, stats)
        baseline = done[0].user_attrs["stats"] if done else stats
        trial.set_user_attr("stats", stats)
        trial.set_constraint("unbalanced_draws", stats["draws"] - stats["balanced"])
        J = value(spec, stats, baseline)
        study.tell(trial, J)
        if progress:
            print(
                f"  trial {trial.number} ({len(done) + 1}/{spec.trials} complete): J = {J:.4g},"
                f" {stats['balanced']}/{stats['draws']} draws balanced, {time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )


def _check_baseline(spec, study, trial, stats):
    """Trial 0, the scenario's own gains, must give a positive finite mean of every objective metric
    on the draws: every other trial's J is measured against it. Else the study ends with an error
    naming the metric (the trial is marked failed)."""
    for m in spec.objective:
        mean = stats[m]["mean"]
        if not (math.isfinite(mean) and mean > 0):
            study.tell(trial, state=_optuna().trial.TrialState.FAIL)
            raise ScenarioError(
                f"{spec.path}: [objective.{m}] the scenario's own gains give mean {m} = {mean} on the draws"
                f" ({stats['draws'] - stats['balanced']} of {stats['draws']} draws not balanced or without a finite"
                f" value): it cannot be the baseline of J; lengthen stop or choose another metric"
            )


def best_trial(study):
    """The completed feasible trial with the least value (the earliest among equals), or None."""
    feasible = [t for t in _complete(study) if t.user_attrs["stats"]["balanced"] == t.user_attrs["stats"]["draws"]]
    return min(feasible, key=lambda t: (t.value, t.number)) if feasible else None


# ---------------------------------------------------------------- the whole command


@dataclass
class TuneResult:
    """A finished study: the ``spec``, its ``trials`` (completed, in order: number, gains, value,
    stats), the ``baseline`` (trial 0: the scenario's own gains) and ``best`` trial (dicts), and the
    ``holdout`` statistics of both on the held-out draws."""

    spec: TuneSpec
    trials: list
    baseline: dict
    best: dict | None
    holdout: dict

    def improvement(self, draws="tuning"):
        """``{metric: fraction}``: how much lower the best gains' mean is than the baseline's, on the
        ``tuning`` or the ``holdout`` draws."""
        if self.best is None:
            raise ValueError(f"{self.spec.name}: no trial kept every draw balanced")
        if draws == "tuning":
            a, b = self.baseline["stats"], self.best["stats"]
        else:
            a, b = self.holdout["baseline"], self.holdout["best"]
        return {m: 1.0 - b[m]["mean"] / a[m]["mean"] for m in self.spec.objective}

    def to_pandas(self):
        """The trials as a ``pandas.DataFrame`` (pandas: the [pandas] extra)."""
        import pandas as pd

        return pd.DataFrame(_trial_rows(self))


def _record(t):
    return {"number": t.number, "gains": dict(t.params), "value": t.value, "stats": t.user_attrs["stats"]}


def tune(spec, out="results", resume=False, workers=None, scheduler=None, timeout=None, fmus=None, progress=False):
    """Run (or with ``resume`` continue) the study of a tune spec and write its outputs.

    Parameters
    ----------
    spec : str, Path or TuneSpec
        A spec's name in ``scenarios/catalogue/tune/``, a ``.toml`` file, or one from :func:`load_tune`.
    out : str or Path
        The results folder; the study and its outputs go to ``OUT/tune/``.
    resume : bool
        Continue the study in ``OUT/tune/NAME.db`` instead of starting a new one.
    workers, scheduler, timeout
        Where each trial's draws run, as for a sweep (scenarios.api.sweep).
    fmus : str or Path, optional
        The folder of the built FMUs.

    Returns
    -------
    TuneResult
        Raises :class:`TuneInterrupted` after SIGINT/SIGTERM (the database keeps the completed trials).
    """
    from scenarios.api import fmu_folder

    fmus = fmu_folder(fmus)
    spec = spec if isinstance(spec, TuneSpec) else load_tune_spec(spec, fmus)
    folder = Path(out) / "tune"
    folder.mkdir(parents=True, exist_ok=True)
    storage = open_study(spec, folder / f"{spec.name}.db", resume, fmus)
    study = run_study(spec, fmus, storage, workers, scheduler, timeout, progress)
    trials = [_record(t) for t in _complete(study)]
    best = best_trial(study)
    holdout = {}
    if best is not None:
        for label, gains in (("baseline", trials[0]["gains"]), ("best", dict(best.params))):
            rows = evaluate_gains(spec, gains, fmus, spec.holdout, workers, scheduler, timeout)
            holdout[label] = statistics(spec, rows)
    result = TuneResult(spec, trials, trials[0], None if best is None else _record(best), holdout)
    write_tune(result, folder)
    return result


def load_tune_spec(spec, fmus=None):
    """The validated tune spec ``spec``: a name in ``scenarios/catalogue/tune/`` or a ``.toml`` file, against
    the FMUs in ``fmus`` (default: scenarios.api.default_fmus)."""
    from scenarios.api import fmu_folder

    return load_tune(spec_file(spec, TUNE_DIR, "tune spec"), fmu_folder(fmus))


def _trial_rows(result):
    best_so_far, rows = math.inf, []
    for t in result.trials:
        s = t["stats"]
        feasible = s["balanced"] == s["draws"]
        best_so_far = min(best_so_far, t["value"]) if feasible else best_so_far
        row = {"trial": t["number"], **t["gains"], "value": t["value"], "balanced": s["balanced"], "draws": s["draws"]}
        row |= {f"{m}_{k}": s[m][k] for m in result.spec.objective for k in ("mean", "p95")}
        rows.append(row | {"feasible": feasible, "best_so_far": best_so_far})
    return rows


def write_tune(result, folder):
    """``NAME.csv``, ``NAME-convergence.png``, ``NAME.toml`` (the best gains), ``NAME.json``, ``NAME.md``."""
    spec, folder = result.spec, Path(folder)
    rows = _trial_rows(result)
    with open(folder / f"{spec.name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _convergence_figure(result, rows, folder / f"{spec.name}-convergence.png")
    if result.best is not None:
        (folder / f"{spec.name}.toml").write_text(gain_set_text(result))
    summary = {
        "tune": spec.name,
        "description": spec.description,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "trials": len(result.trials),
        "draws": len(spec.draws.samples),
        "holdout_draws": len(spec.holdout.samples),
        "objective": spec.objective,
        "units": {m: spec.draws.units.get(m, "1") for m in spec.objective},
        "bounds": {g.target: [g.low, g.high, "log" if g.log else "linear"] for g in spec.gains},
        "baseline": result.baseline,
        "best": result.best,
        "holdout": result.holdout,
    }
    (folder / f"{spec.name}.json").write_text(json.dumps(summary, indent=2, default=float))
    (folder / f"{spec.name}.md").write_text(table(result) + "\n")


def gain_set_text(result):
    """The best gains as a parameter-set file: ``{parameter = value}`` of the tuned component."""
    spec, best = result.spec, result.best
    lines = [
        f"# the best gains of {spec.name} (ballbot tune): trial {best['number']} of {len(result.trials)},",
        f"# seed {spec.seed},",
        f"# scenario {spec.scenario}; a scenario names it after the model's set (station-smc-s2-tuned):",
        f'# parameter_set = ["table5-1-nominal", "gains/{spec.name}.toml"]',
    ]
    return "\n".join(lines + [f"{t.partition('.')[2]} = {v!r}" for t, v in best["gains"].items()]) + "\n"


def table(result):
    """The Markdown table of docs/sweeps.md: gains, then each gain set on the tuning and held-out draws."""
    spec = result.spec
    if result.best is None:
        return f"No trial of {spec.name} kept every draw balanced."
    units = {m: spec.draws.units.get(m, "1") for m in spec.objective}
    lines = ["| gain | bounds | scenario's own | tuned |", "|---|---|---|---|"]
    for g in spec.gains:
        scale = "log" if g.log else "linear"
        lines.append(
            f"| {g.target} | {g.low:g}–{g.high:g} ({scale}) | {g.baseline:g} | {result.best['gains'][g.target]:.4g} |"
        )
    head = ["gains", "draws", "balanced"] + [f"{m} mean [{u}]" for m, u in units.items()]
    head += [f"{m} p95 [{u}]" for m, u in units.items()]
    lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    n, n_hold = len(spec.draws.samples), len(spec.holdout.samples)
    sets = [
        ("scenario's own (trial 0)", f"{n} tuning", result.baseline["stats"]),
        (f"tuned (trial {result.best['number']})", f"{n} tuning", result.best["stats"]),
        ("scenario's own", f"{n_hold} held-out", result.holdout["baseline"]),
        ("tuned", f"{n_hold} held-out", result.holdout["best"]),
    ]
    for label, draws, s in sets:
        cells = [label, draws, f"{s['balanced']}/{s['draws']}"] + [f"{s[m]['mean']:.3g}" for m in units]
        lines.append("| " + " | ".join(cells + [f"{s[m]['p95']:.3g}" for m in units]) + " |")
    better = ", ".join(
        f"{m} {100 * result.improvement('tuning')[m]:.0f} % ({100 * result.improvement('holdout')[m]:.0f} % held out)"
        for m in units
    )
    return "\n".join(lines + ["", f"Lower than the scenario's own gains: {better}."])


def _convergence_figure(result, rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    n = [r["trial"] for r in rows]
    ok = [r["feasible"] for r in rows]
    v = np.array([r["value"] for r in rows], dtype=float)
    finite = np.isfinite(v)
    sel = np.array(ok) & finite
    ax.plot(np.array(n)[sel], v[sel], "o", ms=4, label="trial, every draw balanced")
    bad = ~np.array(ok) & finite
    ax.plot(np.array(n)[bad], v[bad], "x", ms=5, color="C3", label="trial with an unbalanced draw")
    ax.step(n, [r["best_so_far"] for r in rows], where="post", color="C2", label="best so far")
    ax.axhline(sum(result.spec.objective.values()), color="0.5", ls="--", label="scenario's own gains")
    ax.set_yscale("log")
    ax.set_xlabel("trial [count]")
    ax.set_ylabel("objective J (weighted means over baseline) [1]")
    ax.set_title(f"{result.spec.name}: {len(rows)} trials, seed {result.spec.seed}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
