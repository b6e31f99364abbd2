"""Result files of a run: CSV (with a units sidecar in the JSON), JSON metrics, PNG figures, report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .metrics import check_expectations, compute_metrics, metric_unit, rotation_angles

__all__ = ["write_results", "write_report", "evaluate"]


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


def write_results(result, out_dir, figures=True):
    """Write ``NAME.csv``, ``NAME.json`` and the PNG figures; returns the JSON summary (dict)."""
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
    values, checks = evaluate(result)
    pngs = _figures(result, out) if figures and len(result.t) > 1 else []
    summary = {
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
        "warnings": sorted({f"{c}: {m}" for c, log in result.logs.items() for s, m in log if s == "WARNING"}),
    }
    (out / f"{sc.name}.json").write_text(json.dumps(summary, indent=2))
    return summary


def _groups(result):
    """Recorded signals grouped by vector: {"plant.b3": ["plant.b3[1]", ...]}."""
    groups = {}
    for n in result.data:
        groups.setdefault(n.split("[")[0], []).append(n)
    return groups


def _figures(result, out):
    """The PNG figures of a run: the scenario's ``[[figures]]``, or one of its recorded vectors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = result.scenario
    specs = sc.figures or [
        {
            "title": sc.description or sc.name,
            "signals": [g for g in _groups(result) if not g.endswith(("R_b", "R_s"))][:8],
        }
    ]
    paths = []
    for number, spec in enumerate(specs):
        fig = plt.figure(figsize=(8, 6))
        kind = next((k for k in ("xy", "difference", "rotation_error") if k in spec), None)
        if kind is None:
            kind = "overlay" if spec.get("overlay") else "signals"
        _FIGURE_KINDS[kind](fig, result, spec)
        fig.suptitle(spec.get("title", sc.name), fontsize=10)
        fig.tight_layout()
        path = out / f"{sc.name}{'' if number == 0 else f'-{number + 1}'}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def _unit(result, ref):
    return result.units[result.expand(ref)[0]]


def _xy_figure(fig, result, spec):
    """Pairs of signals against each other (a path in the plane)."""
    ax = fig.add_subplot(111)
    xs = spec["xy"]
    for j in range(0, len(xs), 2):
        x, y = result.expand(xs[j])[0], result.expand(xs[j + 1])[0]
        ax.plot(result.data[x], result.data[y], label=f"{xs[j]} vs {xs[j + 1]}", ls="-" if j == 0 else "--")
    ax.set_xlabel(f"{xs[0]} [{_unit(result, xs[0])}]")
    ax.set_ylabel(f"{xs[1]} [{_unit(result, xs[1])}]")
    ax.axis("equal")
    _finish(ax)


def _difference_figure(fig, result, spec):
    """An estimation error a - b, element by element."""
    ax = fig.add_subplot(111)
    a, b = spec["difference"]
    for e, (n, m) in enumerate(zip(result.expand(a), result.expand(b), strict=True)):
        ax.plot(result.t, result.data[n] - result.data[m], color=f"C{e}", label=f"{n} - {m}")
    ax.set_ylabel(f"{a} - {b} [{_unit(result, a)}]")
    ax.set_xlabel("time [s]")
    _finish(ax)


def _rotation_error_figure(fig, result, spec):
    """The rotation angle between two recorded rotation matrices (log scale)."""
    ax = fig.add_subplot(111)
    a, b = spec["rotation_error"]
    angle = rotation_angles(result.data, result.expand(a), result.expand(b))
    ax.semilogy(result.t, np.maximum(angle, 1e-16), label=f"angle between {a} and {b}")
    ax.set_ylabel("rotation angle [rad]")
    ax.set_xlabel("time [s]")
    _finish(ax)


def _overlay_figure(fig, result, spec):
    """One axes: the first signal solid, the next ones dashed, colour by element index."""
    ax = fig.add_subplot(111)
    for j, ref in enumerate(spec["signals"]):
        for e, n in enumerate(result.expand(ref)):
            ax.plot(result.t, result.data[n], color=f"C{e}", ls=["-", "--", ":"][min(j, 2)], label=n)
    units = dict.fromkeys(_unit(result, ref) for ref in spec["signals"])
    ax.set_ylabel(f"{', '.join(spec['signals'])} [{', '.join(units)}]", fontsize=8)
    ax.set_xlabel("time [s]")
    _finish(ax, ncol=2)


def _signals_figure(fig, result, spec):
    """One subplot per signal, sharing the time axis."""
    sigs = spec["signals"]
    axes = fig.subplots(len(sigs), 1, sharex=True, squeeze=False)[:, 0]
    for ax, ref in zip(axes, sigs, strict=True):
        for n in result.expand(ref):
            ax.plot(result.t, result.data[n], label=n.split(".", 1)[1])
        ax.set_ylabel(f"{ref}\n[{_unit(result, ref)}]", fontsize=8)
        _finish(ax)
    axes[-1].set_xlabel("time [s]")


def _finish(ax, ncol=1):
    ax.legend(fontsize=7, ncol=ncol, loc="best")
    ax.grid(True)


_FIGURE_KINDS = {
    "xy": _xy_figure,
    "difference": _difference_figure,
    "rotation_error": _rotation_error_figure,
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
