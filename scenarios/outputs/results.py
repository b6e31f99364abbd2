"""Result files of a run: CSV (with a units sidecar in the JSON), JSON metrics, PNG figures, report."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenarios.format.metrics import check_expectations, compute_metrics, metric_unit, rotation_angles

__all__ = ["write_results", "summarize", "write_report", "evaluate", "read_results", "figure_panels", "draw", "robots"]


#: run statuses whose expectations are not evaluated (the run did not reach its end)
ENDED_EARLY = ("error", "interrupted")


def evaluate(result):
    """Metrics and expectation checks of a run. A run that ended early (an error, an interrupt)
    fails every expectation with ``"evaluated": False``: its metrics describe part of a run."""
    sc = result.scenario
    if len(result.t) < 2:
        values = {name: math.nan for name in sc.metrics}
    else:
        values = compute_metrics(sc.metrics, result.t, result.data, result.expand)
    checks = check_expectations(sc.expect, values)
    for c in checks.values():
        c["evaluated"] = result.status not in ENDED_EARLY
        c["passed"] = c["passed"] and c["evaluated"]
    return values, checks


def _json_number(x):
    return None if isinstance(x, float) and (math.isnan(x) or math.isinf(x)) else x


def write_results(result, out_dir, figures=True, evaluation=None):
    """Write ``NAME.csv``, ``NAME.json`` and the PNG figures; returns the JSON summary (dict).
    ``evaluation``: the run's ``evaluate(result)`` if already computed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    names = list(result.data)
    with open(out / f"{sc.name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time"] + names)
        cols = np.column_stack([result.t] + [result.data[n] for n in names])
        for row in cols:
            w.writerow([repr(float(x)) for x in row])
    values, checks = evaluation or evaluate(result)
    pngs = _figures(result, out) if figures and len(result.t) > 1 else []
    summary = summarize(result, values, checks, pngs)
    (out / f"{sc.name}.json").write_text(json.dumps(summary, indent=2))
    return summary


def summarize(result, values, checks, pngs):
    """The JSON summary of a run: status, metrics with units, expectations, units, figures, robots."""
    sc = result.scenario
    return {
        "scenario": sc.name,
        "description": sc.description,
        "thesis": sc.thesis,
        "status": result.status,
        "message": result.message,
        "passed": result.status not in ENDED_EARLY and all(c["passed"] for c in checks.values()),
        "overrides": sc.overrides,
        "step": sc.step,
        "stop": sc.stop,
        "end_time": float(result.t[-1]) if len(result.t) else sc.start,
        "algorithm": sc.algorithm,
        "wall_time_s": result.wall_time,
        "metrics": {k: _json_number(v) for k, v in values.items()},
        "metric_units": {k: metric_unit(spec, sc.unit) for k, spec in sc.metrics.items()},
        "expectations": {k: {kk: _json_number(vv) for kk, vv in c.items()} for k, c in checks.items()},
        "units": {"time": "s", **result.units},
        "figures": [p.name for p in pngs],
        "figure_specs": figure_specs(result),
        "robots": robots(sc),
        "warnings": sorted({f"{c}: {m}" for c, log in result.logs.items() for s, m in log if s == "WARNING"}),
    }


def robots(sc):
    """``{component: {"r_s": m, "l": m, "held": bool}}``: the scenario's ballbot plants (the
    components with the outputs ``R_b`` and ``gyro``, a body attitude and its sensor, so not an
    observer's estimate, and the parameters ``r_s``, ``l``), with their sphere radius and body CoM
    height, for the animation (scenarios.outputs.animate). ``held``: the plant has no sphere attitude
    output ``R_s``, its ball is held at the origin (the 3D pendulum, (6-31))."""
    found = {}
    for name, comp in sc.components.items():
        var = comp.variables
        if _output(var, "R_b[1,1]") and _output(var, "gyro[1]") and {"r_s", "l"} <= set(var):
            found[name] = {k: float(comp.parameters.get(k, var[k].start)) for k in ("r_s", "l")}
            found[name]["held"] = not _output(var, "R_s[1,1]")
    return found


def _output(variables, name):
    return name in variables and variables[name].causality == "output"


def read_results(out_dir, name):
    """A run read back from ``NAME.csv`` and ``NAME.json`` in ``out_dir``: ``(RunResult, summary)``;
    a missing file is a ``FileNotFoundError`` naming it and the command that writes it."""
    from scenarios.engine.master import RunResult

    out = Path(out_dir)
    for path in (out / f"{name}.csv", out / f"{name}.json"):
        if not path.is_file():
            raise FileNotFoundError(f"no {path}: run 'ballbot run {name}' first (with the same --out)")
    summary = json.loads((out / f"{name}.json").read_text())
    with open(out / f"{name}.csv", newline="") as f:
        header = next(csv.reader(f))
        table = np.loadtxt(f, delimiter=",", ndmin=2).reshape(-1, len(header))
    data = {n: table[:, j] for j, n in enumerate(header[1:], start=1)}
    result = RunResult(None, table[:, 0], data, summary["units"], summary["status"], summary["message"])
    return result, summary


def _groups(result):
    """Recorded signals grouped by vector: {"plant.b3": ["plant.b3[1]", ...]}."""
    groups = {}
    for n in result.data:
        groups.setdefault(n.split("[")[0], []).append(n)
    return groups


def figure_specs(result):
    """The figures of a run: the scenario's ``[[figures]]``, or one of its recorded vectors."""
    sc = result.scenario
    return sc.figures or [
        {
            "title": sc.description or sc.name,
            "signals": [g for g in _groups(result) if not g.endswith(("R_b", "R_s"))][:8],
        }
    ]


@dataclass
class Curve:
    """One line of a figure: ``y`` against ``x``, dashed per ``dash``, coloured by index (None: cycle)."""

    x: np.ndarray
    y: np.ndarray
    label: str
    dash: str = "-"  # "-", "--" or ":"
    color: int | None = None


@dataclass
class Panel:
    """One axes of a figure: its curves and labels (units in brackets)."""

    xlabel: str
    ylabel: str
    curves: list
    equal: bool = False  # equal scales (a path in the plane)
    logy: bool = False
    ncol: int = 1  # legend columns
    #: a map drawn under the curves: ``(x (m,), y (k,), z (m, k), its colour-bar label)``
    image: tuple | None = None


def figure_panels(result, spec):
    """The panels of one figure spec (``xy``, ``difference``, ``rotation_error``, ``spectrogram``,
    ``overlay`` or ``signals``) from a run's recorded signals, for any renderer (PNG here, the HTML report)."""
    kind = next((k for k in ("xy", "difference", "rotation_error", "spectrogram") if k in spec), None)
    if kind is None:
        kind = "overlay" if spec.get("overlay") else "signals"
    return _FIGURE_KINDS[kind](result, spec)


def _figures(result, out):
    """The PNG figures of a run, one file per figure spec."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = result.scenario
    paths = []
    for number, spec in enumerate(figure_specs(result)):
        fig = plt.figure(figsize=(8, 6))
        draw(fig, figure_panels(result, spec))
        fig.suptitle(spec.get("title", sc.name), fontsize=10)
        fig.tight_layout()
        path = out / f"{sc.name}{'' if number == 0 else f'-{number + 1}'}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def draw(fig, panels):
    """Matplotlib axes of ``panels``, one above the other, sharing the x axis."""
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axes, panels, strict=True):
        if panel.image is not None:
            x, y, z, label = panel.image
            mesh = ax.pcolormesh(x, y, z.T, shading="nearest", cmap="viridis")
            fig.colorbar(mesh, ax=ax, label=label)
        for c in panel.curves:
            plot = ax.semilogy if panel.logy else ax.plot
            plot(c.x, c.y, ls=c.dash, color=None if c.color is None else f"C{c.color}", label=c.label)
        ax.set_ylabel(panel.ylabel, fontsize=8)
        if panel.equal:
            ax.axis("equal")
        ax.legend(fontsize=7, ncol=panel.ncol, loc="best")
        ax.grid(True)
    axes[-1].set_xlabel(panels[-1].xlabel)


def _unit(result, ref):
    return result.units[result.expand(ref)[0]]


def _xy_figure(result, spec):
    """Pairs of signals against each other (a path in the plane)."""
    xs = spec["xy"]
    curves = []
    for j in range(0, len(xs), 2):
        x, y = result.expand(xs[j])[0], result.expand(xs[j + 1])[0]
        curves.append(Curve(result.data[x], result.data[y], f"{xs[j]} vs {xs[j + 1]}", "-" if j == 0 else "--"))
    xlabel, ylabel = (f"{ref} [{_unit(result, ref)}]" for ref in xs[:2])
    return [Panel(xlabel, ylabel, curves, equal=True)]


def _difference_figure(result, spec):
    """An estimation error a - b, element by element."""
    a, b = spec["difference"]
    curves = [
        Curve(result.t, result.data[n] - result.data[m], f"{n} - {m}", color=e)
        for e, (n, m) in enumerate(zip(result.expand(a), result.expand(b), strict=True))
    ]
    return [Panel("time [s]", f"{a} - {b} [{_unit(result, a)}]", curves)]


def _rotation_error_figure(result, spec):
    """The rotation angle between two recorded rotation matrices (log scale)."""
    a, b = spec["rotation_error"]
    angle = rotation_angles(result.data, result.expand(a), result.expand(b))
    curve = Curve(result.t, np.maximum(angle, 1e-16), f"angle between {a} and {b}")
    return [Panel("time [s]", "rotation angle [rad]", [curve], logy=True)]


def _spectrogram_figure(result, spec):
    """The spectrogram (dB) of a recorded vector (the gyro) with each wheel's expected ripple
    frequency n |phi_j'| / 2 pi from the recorded wheel angles drawn over it (docs/ripple.md)."""
    from scenarios.format.spectrum import spectrogram, wheel_frequencies

    ref, angles = spec["spectrogram"], spec["angles"]
    x = np.column_stack([result.data[n] for n in result.expand(ref)])
    centres, freqs, power = spectrogram(result.t, x, spec.get("window", 0.25), pad=2)
    keep = freqs <= spec.get("f_max", 100.0)
    z = 10.0 * np.log10(np.maximum(power[:, keep], 1e-30))
    f = wheel_frequencies(result.t, np.column_stack([result.data[n] for n in result.expand(angles)]), spec["switches"])
    curves = [Curve(result.t, f[:, j], f"n |{n}'| / 2 pi", "--", j) for j, n in enumerate(result.expand(angles))]
    unit = _unit(result, ref)
    image = (centres, freqs[keep], z, f"power of {ref} [dB re 1 ({unit})2]") if len(centres) else None  # shorter
    return [Panel("time [s]", "frequency [Hz]", curves, image=image)]  # than a window: the frequencies alone


def _overlay_figure(result, spec):
    """One axes: the first signal solid, the next ones dashed, colour by element index."""
    curves = [
        Curve(result.t, result.data[n], n, ["-", "--", ":"][min(j, 2)], e)
        for j, ref in enumerate(spec["signals"])
        for e, n in enumerate(result.expand(ref))
    ]
    units = dict.fromkeys(_unit(result, ref) for ref in spec["signals"])
    return [Panel("time [s]", f"{', '.join(spec['signals'])} [{', '.join(units)}]", curves, ncol=2)]


def _signals_figure(result, spec):
    """One panel per signal, sharing the time axis."""
    return [
        Panel(
            "time [s]",
            f"{ref}\n[{_unit(result, ref)}]",
            [Curve(result.t, result.data[n], n.split(".", 1)[1]) for n in result.expand(ref)],
        )
        for ref in spec["signals"]
    ]


_FIGURE_KINDS = {
    "xy": _xy_figure,
    "difference": _difference_figure,
    "rotation_error": _rotation_error_figure,
    "spectrogram": _spectrogram_figure,
    "overlay": _overlay_figure,
    "signals": _signals_figure,
}


def write_report(out_dir):
    """Write ``report.md``: a metrics table of every result in ``out_dir`` and all figures."""
    out = Path(out_dir)
    summaries = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    lines = [
        "# ballbot-fmi scenario report",
        "",
        "| scenario | thesis | status | passed | end time [s] | metrics |",
        "|---|---|---|---|---|---|",
    ]
    for s in summaries:
        metrics = "; ".join(f"{k} = {_fmt(v, s['metric_units'][k])}" for k, v in s["metrics"].items())
        lines.append(
            f"| {s['scenario']} | {s['thesis']} | {s['status']} | {'yes' if s['passed'] else '**no**'} "
            f"| {s['end_time']:.3f} | {metrics} |"
        )
    for s in summaries:
        lines += ["", f"## {s['scenario']}", "", s["description"], ""]
        if s["message"]:
            lines += [f"Run: {s['message']}", ""]
        lines += _side_by_side(s["metrics"], s["metric_units"])
        for name, c in s["expectations"].items():
            unit = s["metric_units"][name]
            bounds = " and ".join(f"{k} {_fmt(c[k], unit)}" for k in ("min", "max") if k in c)
            verdict = (
                "not evaluated (the run ended early)"
                if not c.get("evaluated", True)
                else ("pass" if c["passed"] else "FAIL")
            )
            lines.append(f"- {name} = {_fmt(c['value'], unit)} (expected {bounds}): {verdict}")
        for fig in s["figures"]:
            lines += ["", f"![{s['scenario']}]({fig})"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _side_by_side(metrics, units):
    """Metrics named ``<pipeline>_<metric>`` for two or more pipelines, as one table."""
    split = [k.split("_", 1) for k in metrics if "_" in k]
    prefixes = sorted({p for p, _ in split})
    names = sorted({n for _, n in split}, key=[n for _, n in split].index)
    if len(prefixes) < 2 or any(f"{p}_{n}" not in metrics for p in prefixes for n in names):
        return []
    rows = ["| metric | unit | " + " | ".join(prefixes) + " |", "|---|---|" + "---|" * len(prefixes)]
    rows += [
        f"| {n} | {units[f'{prefixes[0]}_{n}']} | " + " | ".join(_fmt(metrics[f"{p}_{n}"]) for p in prefixes) + " |"
        for n in names
    ]
    return rows + [""]


def _fmt(v, unit=""):
    """A metric value for the report, with its unit (none for dimensionless values)."""
    if v is None:
        return "n/a"
    text = f"{v:.4g}" if isinstance(v, float) else str(v)
    return f"{text} {unit}" if unit and unit != "1" else text
