"""The Python API: run a scenario, look at its result, sweep and tune, from a script or a notebook.

The ``ballbot`` command is a thin layer over these functions, so both always agree::

    import scenarios

    r = scenarios.run("station-smc-s2", set={"ctrl.k": 20.0}, stop=5.0)
    r.status, r.passed, r.metrics["final_error"], r.metric_units["final_error"]
    p = r.signals["plant.p"]          # numpy (n, 2), p.unit == "m"; R_b gives (n, 3, 3)
    r.to_pandas()                     # a DataFrame indexed by time (pandas: the [pandas] extra)
    r.plot("plant.p", "plant.b3")     # a matplotlib Figure; r.plot() draws the scenario's figures
    r.animate()                       # the 3D page, inline in Jupyter; .save("run.html")
    r.save("results")                 # what `ballbot run` writes: NAME.csv, NAME.json, PNGs

    s = scenarios.sweep("mc-uncertainty", workers=2)   # the table: s.rows, s.to_pandas(), s.summary
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .format.scenario import SCENARIO_DIR, Scenario, ScenarioError, load_scenario, spec_file

__all__ = [
    "run",
    "load",
    "sweep",
    "load_sweep_spec",
    "Result",
    "Signals",
    "Signal",
    "AnimationView",
    "SweepResult",
    "default_fmus",
]

#: the project this package belongs to (the source checkout of an editable install)
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def default_fmus():
    """``$BALLBOT_FMUS``, else the project's ``build/fmus``: the same folder from any working
    directory, where ``ballbot build`` puts the FMUs."""
    return os.environ.get("BALLBOT_FMUS") or str(PROJECT_ROOT / "build" / "fmus")


def scenario_path(name):
    """The file of a shipped scenario ``name``, or ``name`` itself if it is a ``.toml`` path."""
    return spec_file(name, SCENARIO_DIR, "scenario")


def fmus_problem(fmus):
    """Why no scenario can run with the FMUs of folder ``fmus``, or ''."""
    folder = Path(fmus)
    if not folder.is_dir() or not any(folder.glob("*.fmu")):
        return f"no FMUs in {folder.resolve()}: run 'ballbot build' (it builds into {default_fmus()}), or give fmus"
    return ""


def fmu_folder(fmus=None):
    """The FMU folder ``fmus`` (default :func:`default_fmus`) as a string, or ``ScenarioError``
    saying why no scenario can run with it."""
    fmus = str(fmus or default_fmus())
    problem = fmus_problem(fmus)
    if problem:
        raise ScenarioError(problem)
    return fmus


def load(name_or_path, set=None, stop=None, fmus=None):  # noqa: A002  (the issue's keyword)
    """The validated :class:`~scenarios.format.scenario.Scenario` ``name_or_path`` (a shipped name or a
    ``.toml`` file) with ``set = {"comp.var": value}`` and ``stop`` (s) replaced, against the FMUs in
    ``fmus`` (default :func:`default_fmus`). Raises ``ScenarioError`` naming file, line and key."""
    return load_scenario(scenario_path(name_or_path), fmu_folder(fmus), dict(set or {}), stop)


def run(name_or_path, set=None, stop=None, fmus=None, progress=False):  # noqa: A002
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    name_or_path : str, Path or Scenario
        A shipped scenario's name (``ballbot list``), a ``.toml`` file, or a scenario from :func:`load`.
    set : dict, optional
        ``{"comp.var": value}``: parameter or constant-input values replaced, validated like the
        file's (``ballbot run --set``).
    stop : float, optional
        The stop time (s), on the scenario's grid.
    fmus : str or Path, optional
        The folder of the built FMUs (default ``$BALLBOT_FMUS``, else the project's ``build/fmus``).
    progress : bool
        Print the progress to stderr.

    Returns
    -------
    Result
        Never raises for an FMU failure: ``status`` is then ``"error"`` with the message, and the
        samples recorded so far are kept. An invalid scenario raises ``ScenarioError`` before anything runs.
    """
    from .engine.master import run as master_run

    if isinstance(name_or_path, Scenario):
        if set or stop is not None or fmus is not None:
            raise ScenarioError("set, stop and fmus apply when the scenario is loaded: pass its name or file")
        sc = name_or_path
    else:
        sc = load(name_or_path, set, stop, fmus)
    return Result(master_run(sc, progress=progress))


class Signal(np.ndarray):
    """A recorded signal: a numpy array with its ``unit`` (SI, as in the FMU's model description)
    and ``name``. Slices keep the unit; a computation returns a plain array (its unit is yours)."""

    unit: str
    name: str

    def __new__(cls, values, unit, name):
        obj = np.asarray(values).view(cls)
        obj.unit, obj.name = unit, name
        obj.setflags(write=False)  # a view of the recorded data: save() and to_pandas() write what ran
        return obj

    def __array_finalize__(self, obj):
        self.unit = getattr(obj, "unit", "")
        self.name = getattr(obj, "name", "")

    def __array_wrap__(self, out, context=None, return_scalar=False):
        out = np.asarray(out).view(np.ndarray)
        return out[()] if return_scalar else out


class Signals(Mapping):
    """The recorded signals of a run by name: ``signals["plant.p[1]"]`` is one column (n,),
    ``signals["plant.p"]`` the vector (n, 2), ``signals["plant.R_b"]`` the matrix (n, 3, 3); each a
    :class:`Signal` with its unit. Iterates over the recorded columns."""

    def __init__(self, result):
        self._r = result

    def __getitem__(self, name):
        cols = self._r.expand(name)
        if not cols:
            from .format.scenario import _did_you_mean

            groups = list(dict.fromkeys(c.split("[")[0] for c in self._r.data))
            raise KeyError(f"'{name}' is not recorded{_did_you_mean(name, groups + list(self._r.data))}")
        unit = self._r.units[cols[0]]
        if cols == [name]:
            return Signal(self._r.data[name], unit, name)
        x = np.column_stack([self._r.data[c] for c in cols])
        if "," in cols[0]:  # a matrix name[i,j], row by row
            rows, columns = (int(k) for k in cols[-1].split("[")[1].rstrip("]").split(","))
            x = x.reshape(len(x), rows, columns)
        return Signal(x, unit, name)

    def __iter__(self):
        return iter(self._r.data)

    def __len__(self):
        return len(self._r.data)

    def unit(self, name):
        """The unit of a recorded signal (a column, vector or matrix name)."""
        return self[name].unit


class Result:
    """A run: what ``ballbot run`` writes, as Python objects.

    Attributes
    ----------
    name : str
        The scenario's name.
    scenario : Scenario
        The validated scenario that ran (its overrides in ``scenario.overrides``).
    t : Signal
        Recorded times (s), shape (n,).
    signals : Signals
        The recorded signals by name, numpy with units.
    metrics, metric_units : dict
        The scenario's metrics ``{name: value}`` and ``{name: unit}``.
    expectations : dict
        ``{name: {"value", "min", "max", "passed", "evaluated"}}``.
    status, message : str
        ``ok``, ``stopped`` (``stop_when``), ``error`` or ``interrupted``, and why.
    passed : bool
        The run reached its end and every expectation holds.
    """

    def __init__(self, run_result):
        from .format.metrics import metric_unit
        from .outputs.results import ENDED_EARLY, evaluate

        self.run_result = run_result
        sc = self.scenario = run_result.scenario
        self.name = sc.name
        self.status, self.message = run_result.status, run_result.message
        self.t = Signal(run_result.t, "s", "time")
        self.signals = Signals(run_result)
        self.metrics, self.expectations = evaluate(run_result)
        self.metric_units = {k: metric_unit(spec, sc.unit) for k, spec in sc.metrics.items()}
        self.passed = self.status not in ENDED_EARLY and all(c["passed"] for c in self.expectations.values())

    def __repr__(self):
        verdict = "passed" if self.passed else "FAILED"
        return f"<Result {self.name}: {self.status}, {len(self.t)} rows, expectations {verdict}>"

    def save(self, out="results", figures=True):
        """Write ``NAME.csv``, ``NAME.json`` and the PNG figures into ``out`` (what ``ballbot run``
        writes); returns the JSON summary."""
        from .outputs.results import write_results

        return write_results(self.run_result, out, figures, (self.metrics, self.expectations))

    def summary(self):
        """The JSON summary of the run (``NAME.json`` without its figure files)."""
        from .outputs.results import summarize

        return summarize(self.run_result, self.metrics, self.expectations, [])

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the recorded columns indexed by ``time`` (s); the unit of each
        column in ``df.attrs["units"]``. Needs pandas (``pip install 'ballbot-fmi[pandas]'``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_pandas needs pandas: pip install 'ballbot-fmi[pandas]'") from None
        df = pd.DataFrame(dict(self.run_result.data), index=pd.Index(np.asarray(self.t), name="time"))
        df.attrs["units"] = {"time": "s", **self.run_result.units}
        return df

    def plot(self, *signals, overlay=False, title=None):
        """Matplotlib figures: with ``signals`` (names of recorded vectors or columns) one figure
        titled ``title``, a panel per signal (``overlay``: one axes); without, the scenario's own
        figures (``[[figures]]``, as in the PNGs, with their titles). Returns the Figure, or the list."""
        import matplotlib.pyplot as plt

        from .outputs.results import draw, figure_panels, figure_specs

        for s in signals:
            self.signals[s]  # noqa: B018  (a name that is not recorded is a KeyError naming it)
        specs = [{"title": title or self.name, "signals": list(signals), "overlay": overlay}] if signals else None
        figures = []
        for spec in specs or figure_specs(self.run_result):
            fig = plt.figure(figsize=(8, 6))
            draw(fig, figure_panels(self.run_result, spec))
            fig.suptitle(spec.get("title", self.name), fontsize=10)
            fig.tight_layout()
            figures.append(fig)
        return figures[0] if signals else figures

    def animate(self, *overlays, fps=30.0):
        """The 3D animation of the run (``ballbot animate``), with the robots of the results
        ``overlays`` at the same times: an :class:`AnimationView`, shown inline in Jupyter."""
        from .outputs.animate import animation

        anim = animation(
            self.name, self.run_result, self.summary(), [(o.name, o.run_result, o.summary()) for o in overlays], fps
        )
        return AnimationView(anim)


@dataclass
class AnimationView:
    """A run's 3D page (``scenarios.outputs.animate``): ``html()`` the self-contained page, ``save(path)``
    writes it, and Jupyter shows it inline (``_repr_html_``: the page in an iframe, so its script
    and plotly.js stay inside)."""

    animation: object
    height: int = 760

    def html(self):
        """The whole offline page (plotly.js inlined, nothing fetched)."""
        from .outputs.animate import page_text

        return page_text(self.animation)

    def save(self, path):
        """Write the page to ``path``; returns the path."""
        from .outputs.animate import write_page

        return write_page(self.animation, path)

    def _repr_html_(self):
        from html import escape

        return (
            f'<iframe srcdoc="{escape(self.html(), quote=True)}" style="width: 100%; height: {self.height}px;'
            ' border: none" title="ballbot animation"></iframe>'
        )


@dataclass
class SweepResult:
    """A sweep's table: ``rows`` (one dict per run: pipeline, run, overrides, status, message,
    metrics, success), its ``summary`` (what ``NAME.json`` holds) and the ``sweep`` spec."""

    sweep: object
    rows: list
    seconds: float
    executor: str

    @property
    def summary(self):
        """Success rates, metric statistics, region of attraction, failed runs (``NAME.json``)."""
        from .studies.sweeping import summarize

        return summarize(self.sweep, self.rows, self.seconds, self.executor)

    def to_pandas(self):
        """The rows as a ``pandas.DataFrame``; the unit of each metric in ``df.attrs["units"]``."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SweepResult.to_pandas needs pandas: pip install 'ballbot-fmi[pandas]'") from None
        df = pd.DataFrame(self.rows)
        df.attrs["units"] = dict(self.sweep.units)
        return df

    def save(self, out="results/sweeps"):
        """Write ``NAME.csv``, ``NAME.json`` and the figures into ``out`` (``ballbot sweep``); returns the summary."""
        from .studies.sweeping import write_sweep

        return write_sweep(self.sweep, self.rows, self.seconds, out, self.executor)[0]


def load_sweep_spec(spec, fmus=None):
    """The validated sweep spec ``spec``: a name in ``scenarios/catalogue/sweeps/`` or a ``.toml`` file."""
    from .studies.sweeping import SWEEP_DIR, load_sweep

    return load_sweep(spec_file(spec, SWEEP_DIR, "sweep"), fmu_folder(fmus))


def executor_label(workers=None, scheduler=None):
    """Where a sweep's runs go, in words."""
    return f"Dask scheduler {scheduler}" if scheduler else f"{workers or 'one per core'} worker(s)"


def sweep(spec, workers=None, scheduler=None, timeout=None, journal=None, fmus=None, progress=False):
    """Run a sweep spec and return its table.

    Parameters
    ----------
    spec : str, Path or Sweep
        A sweep spec's name in ``scenarios/catalogue/sweeps/``, a ``.toml`` file, or one from :func:`load_sweep_spec`.
    workers : int, optional
        Local worker processes (default one per core; 1 runs serially in this process).
    scheduler : str or distributed.Client, optional
        A Dask scheduler's address (or a client): the runs go to its cluster.
    timeout : float, optional
        Seconds a run may take before it is stopped and recorded as failed.
    journal : str or Path, optional
        A JSON-lines file of finished runs: those already in it are not run again (resume).
    fmus : str or Path, optional
        The folder of the built FMUs.
    progress : bool
        Print the progress to stderr.

    Returns
    -------
    SweepResult
        Raises ``scenarios.studies.sweeping.SweepInterrupted`` after SIGINT/SIGTERM (the journal keeps
        the finished runs).
    """
    from .studies.sweeping import Sweep, run_sweep

    fmus = str(fmus or default_fmus())
    s = spec if isinstance(spec, Sweep) else load_sweep_spec(spec, fmus)
    rows, seconds = run_sweep(
        s, fmus, workers=workers, scheduler=scheduler, progress=progress, journal=journal, timeout=timeout
    )
    return SweepResult(s, rows, seconds, executor_label(workers, scheduler))
