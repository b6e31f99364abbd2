"""Result files of a run: CSV (with a units sidecar in the JSON), JSON metrics, PNG figures, report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .metrics import check_expectations, compute_metrics, metric_unit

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
        if "xy" in spec:
            ax = fig.add_subplot(111)
            xs = spec["xy"]
            for j in range(0, len(xs), 2):
                ax.plot(
                    result.data[result.expand(xs[j])[0]],
                    result.data[result.expand(xs[j + 1])[0]],
                    label=f"{xs[j]} vs {xs[j + 1]}",
                    ls="-" if j == 0 else "--",
                )
            ax.set_xlabel(f"{xs[0]} [{result.units[result.expand(xs[0])[0]]}]")
            ax.set_ylabel(f"{xs[1]} [{result.units[result.expand(xs[1])[0]]}]")
            ax.axis("equal")
            ax.legend(fontsize=7)
            ax.grid(True)
        elif "difference" in spec or "rotation_error" in spec:
            # estimation errors: a - b elementwise, or the rotation angle between two matrices
            ax = fig.add_subplot(111)
            a, b = spec.get("difference") or spec["rotation_error"]
            A = np.column_stack([result.data[n] for n in result.expand(a)])
            B = np.column_stack([result.data[n] for n in result.expand(b)])
            if "difference" in spec:
                for e, n in enumerate(result.expand(a)):
                    ax.plot(result.t, A[:, e] - B[:, e], color=f"C{e}", label=f"{n} - {result.expand(b)[e]}")
                ax.set_ylabel(f"{a} - {b} [{result.units[result.expand(a)[0]]}]")
            else:
                Re = np.einsum("kji,kjl->kil", B.reshape(-1, 3, 3), A.reshape(-1, 3, 3))
                s_ = 0.5 * np.stack(
                    (Re[:, 2, 1] - Re[:, 1, 2], Re[:, 0, 2] - Re[:, 2, 0], Re[:, 1, 0] - Re[:, 0, 1]), 1
                )
                ang = np.arctan2(np.linalg.norm(s_, axis=1), 0.5 * (np.trace(Re, axis1=1, axis2=2) - 1.0))
                ax.semilogy(result.t, np.maximum(ang, 1e-16), label=f"angle between {a} and {b}")
                ax.set_ylabel("rotation angle [rad]")
            ax.set_xlabel("time [s]")
            ax.legend(fontsize=7)
            ax.grid(True)
        elif spec.get("overlay"):
            # one axes: the first signal solid, the next ones dashed, colour by element index
            ax = fig.add_subplot(111)
            for j, ref in enumerate(spec["signals"]):
                for e, n in enumerate(result.expand(ref)):
                    ax.plot(result.t, result.data[n], color=f"C{e}", ls=["-", "--", ":"][min(j, 2)], label=n)
            units = dict.fromkeys(result.units[result.expand(ref)[0]] for ref in spec["signals"])
            ax.set_ylabel(f"{', '.join(spec['signals'])} [{', '.join(units)}]", fontsize=8)
            ax.set_xlabel("time [s]")
            ax.legend(fontsize=7, ncol=2)
            ax.grid(True)
        else:
            sigs = spec["signals"]
            axes = fig.subplots(len(sigs), 1, sharex=True, squeeze=False)[:, 0]
            for ax, ref in zip(axes, sigs, strict=False):
                for n in result.expand(ref):
                    ax.plot(result.t, result.data[n], label=n.split(".", 1)[1])
                unit = result.units[result.expand(ref)[0]]
                ax.set_ylabel(f"{ref}\n[{unit}]", fontsize=8)
                ax.legend(fontsize=7, loc="best")
                ax.grid(True)
            axes[-1].set_xlabel("time [s]")
        fig.suptitle(spec.get("title", sc.name), fontsize=10)
        fig.tight_layout()
        path = out / f"{sc.name}{'' if number == 0 else f'-{number + 1}'}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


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
