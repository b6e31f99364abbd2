"""``results/report.html``: every result with its description, thesis section, metrics with units
and the verdict of each expectation, its figures as interactive plots (zoom, hover), its 3D
animation, and the sweeps' regions of attraction. One self-contained page: plotly.js once,
inline; figure data decimated (min and max per bucket, so a chatter's envelope survives),
animations at a lower display rate than ``ballbot animate`` and drawn one at a time on demand."""

from __future__ import annotations

import json
from html import escape
from pathlib import Path

import numpy as np

from scenarios.outputs.animate import (
    AnimationError,
    animation,
    animation_data,
    line,
    page_html,
    script_json,
    stacked_layout,
    typed,
    viewer_html,
)
from scenarios.outputs.results import _fmt, figure_panels, read_results

__all__ = ["write_report_html", "decimate"]

REPORT_FPS = 10.0  # display rate of the report's animations (frames per second of simulated time)
POINTS = 300  # buckets per curve of a figure (two points each)
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"]
DASH = {"-": "solid", "--": "dash", ":": "dot"}


def decimate(x, y, buckets=POINTS):
    """At most ``2 buckets`` points of the curve (x, y): in each of ``buckets`` runs of consecutive
    samples (the last one shorter) its minimum and maximum of y, in their order (a curve's envelope
    is kept; NaN samples are never chosen over a number)."""
    x, y = np.asarray(x), np.asarray(y, dtype=float)
    n = len(y)
    if n <= 2 * buckets:
        return x, y
    size = -(-n // buckets)  # ceil
    padded = np.full(size * buckets, np.nan)
    padded[:n] = y
    runs = padded.reshape(buckets, size)
    valid = ~np.all(np.isnan(runs), axis=1)
    low = np.where(np.isnan(runs), np.inf, runs).argmin(axis=1)
    high = np.where(np.isnan(runs), -np.inf, runs).argmax(axis=1)
    start = np.arange(buckets) * size
    idx = np.unique(np.concatenate([(start + low)[valid], (start + high)[valid]]))
    return x[idx], y[idx]


def panels_figure(panels, title):
    """A plotly.js figure of scenarios.outputs.results panels (SVG line traces: no WebGL context)."""
    data = []
    for row, panel in enumerate(panels, start=1):
        if panel.image is not None:
            x, y, z, label = panel.image
            axes = {} if row == 1 else {"xaxis": f"x{row}", "yaxis": f"y{row}"}
            data.append(
                {"type": "heatmap", "x": typed(x), "y": typed(y), "z": np.asarray(z, "<f4").T.round(1).tolist(),
                 "colorscale": "Viridis", "colorbar": {"title": {"text": escape(label)}}, "name": label, **axes}
            )  # fmt: skip
        for c in panel.curves:
            colour = {} if c.color is None else {"color": PALETTE[c.color % len(PALETTE)]}
            data.append(line(*decimate(c.x, c.y), c.label, row, dash=DASH[c.dash], width=1.5, **colour))
    layout = stacked_layout(
        [p.ylabel.replace("\n", " ") for p in panels],
        panels[-1].xlabel,
        gap=0.08,
        title={"text": escape(title), "font": {"size": 13}},
        height=260 + 170 * len(panels),
        margin={"l": 60, "r": 10, "t": 40, "b": 40},
        legend={"font": {"size": 9}},
        hovermode="closest",
    )
    for row, panel in enumerate(panels, start=1):
        axis = layout[f"yaxis{'' if row == 1 else row}"]
        if panel.logy:
            axis["type"] = "log"
        if panel.equal:
            axis |= {"scaleanchor": "x", "scaleratio": 1}
    return {"data": data, "layout": layout}


def _plot_html(fig, element_id):
    """A plot drawn when it scrolls into view (viewer.js), its plotly.js figure as embedded JSON."""
    return (
        f'<div class="plot" id="{element_id}"></div>'
        f'<script type="application/json" class="ballbot-plot" data-for="{element_id}">{script_json(fig)}</script>'
    )


def _row(cells, tag="td"):
    """A table row of HTML cells (escaped by the caller)."""
    return "<tr>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>"


def _verdict(c):
    if not c.get("evaluated", True):
        return '<span class="fail">not evaluated (the run ended early)</span>'
    return '<span class="pass">pass</span>' if c["passed"] else '<span class="fail">FAIL</span>'


def _metrics_table(s):
    """Metric, value, unit, expected bounds and verdict, one row per metric."""
    rows = []
    for name, value in s["metrics"].items():
        unit = s["metric_units"].get(name, "")
        c = s["expectations"].get(name)
        bounds = " and ".join(f"{k} {_fmt(c[k], unit)}" for k in ("min", "max") if k in c) if c else ""
        cells = [escape(name), escape(_fmt(value)), escape(unit), escape(bounds), _verdict(c) if c else ""]
        rows.append(_row(cells))
    head = _row(["metric", "value", "unit", "expected", "verdict"], "th")
    return f"<table>{head}{''.join(rows)}</table>"


def _figures_html(result, s, number):
    return "".join(
        _plot_html(panels_figure(figure_panels(result, spec), spec.get("title", s["scenario"])), f"plot-{number}-{j}")
        for j, spec in enumerate(s.get("figure_specs", []))
    )


def _animation_html(result, s, number):
    try:
        anim = animation(s["scenario"], result, s, fps=REPORT_FPS)
    except AnimationError as e:
        return f"<p>No animation: {escape(str(e))}</p>"
    return viewer_html(animation_data(anim), f"animation-{number}", lazy=True)


def _recorded_html(out, s, number):
    """The figures and the animation of a result, from its CSV (read once)."""
    try:
        result, _ = read_results(out, s["scenario"])
    except FileNotFoundError as e:
        return f"<p>{escape(str(e))}</p>"
    return f"{_figures_html(result, s, number)}\n{_animation_html(result, s, number)}"


def _scenario_section(out, s, number):
    passed = '<span class="pass">passed</span>' if s["passed"] else '<span class="fail">FAILED</span>'
    message = f"<p>Run: {escape(s['message'])}</p>" if s["message"] else ""
    warnings = "".join(f"<li>{escape(w)}</li>" for w in s.get("warnings", []))
    return f"""<section id="{escape(s["scenario"])}">
<h2>{escape(s["scenario"])}</h2>
<p>{escape(s["description"])}</p>
<p>Thesis section {escape(str(s["thesis"]))}; status {escape(s["status"])}, end time {s["end_time"]:.3f} s,
step {s["step"]:g} s; expectations {passed}.</p>{message}{f"<ul>{warnings}</ul>" if warnings else ""}
{_metrics_table(s)}
{_recorded_html(out, s, number)}
</section>"""


def roa_figure(summary):
    """The region of attraction of a sweep as a polar plot: largest recovered tilt (deg) by
    tilt direction (deg), one closed curve per pipeline (and value of the other varied
    parameters); a cross where a run without outcome cut the walk (a lower bound there)."""
    data = []
    cut = summary.get("region_of_attraction_cut_by_runs_without_outcome", {})
    for e, (key, by_dir) in enumerate(summary["region_of_attraction"].items()):
        theta = [float(d) for d in by_dir] + [float(next(iter(by_dir)))]
        r = list(by_dir.values()) + [next(iter(by_dir.values()))]
        colour = PALETTE[e % len(PALETTE)]
        data.append({"type": "scatterpolar", "theta": theta, "r": r, "name": key, "mode": "lines+markers",
                     "line": {"color": colour}})  # fmt: skip
        if key in cut:
            data.append({"type": "scatterpolar", "theta": [float(d) for d in cut[key]],
                         "r": [by_dir[d] for d in cut[key]], "mode": "markers",
                         "marker": {"symbol": "x", "size": 10, "color": colour},
                         "name": f"{key}: cut by a run without outcome"})  # fmt: skip
    layout = {
        "title": {"text": f"{escape(summary['sweep'])}: largest recoverable tilt [deg] by tilt direction [deg]"},
        "polar": {"radialaxis": {"title": {"text": "tilt [deg]"}}, "angularaxis": {"direction": "counterclockwise"}},
        "height": 560,
        "legend": {"font": {"size": 9}},
    }
    return {"data": data, "layout": layout}


def _stats_table(summary):
    """Per pipeline and metric: mean, 5 %, 50 %, 95 % of the runs that ended normally."""
    units = summary.get("units", {})
    rows = [
        _row(
            [escape(p), escape(m), escape(units.get(m, ""))] + [_fmt(st[k]) for k in ("mean", "p05", "p50", "p95", "n")]
        )
        for p, metrics in summary.get("metrics", {}).items()
        for m, st in metrics.items()
        if st
    ]
    head = _row(["pipeline", "metric", "unit", "mean", "5 %", "50 %", "95 %", "n"], "th")
    return f"<table>{head}{''.join(rows)}</table>" if rows else ""


def _sweep_section(summary, number):
    rates = "".join(
        _row([escape(p), "-" if v is None else f"{100 * v:.0f} %"]) for p, v in summary["success_rate"].items()
    )
    roa = _plot_html(roa_figure(summary), f"sweep-{number}") if "region_of_attraction" in summary else ""
    return f"""<section id="sweep-{escape(summary["sweep"])}">
<h2>sweep {escape(summary["sweep"])}</h2>
<p>{escape(summary["description"])}</p>
<p>{summary["runs"]} runs, {summary["runs_without_outcome"]} without an outcome.</p>
<table>{_row(["pipeline", "success rate"], "th")}{rates}</table>
{roa}
{_stats_table(summary)}
</section>"""


def _contents(summaries, sweeps):
    rows = "".join(
        _row(
            [
                f'<a href="#{escape(s["scenario"])}">{escape(s["scenario"])}</a>',
                escape(str(s["thesis"])),
                escape(s["status"]),
                "yes" if s["passed"] else '<span class="fail">no</span>',
            ]
        )
        for s in summaries
    )
    links = "".join(f'<li><a href="#sweep-{escape(w["sweep"])}">{escape(w["sweep"])}</a></li>' for w in sweeps)
    table = f"<table>{_row(['scenario', 'thesis', 'status', 'passed'], 'th')}{rows}</table>"
    return table + (f"<p>Sweeps:</p><ul>{links}</ul>" if links else "")


def write_report_html(out_dir):
    """Write ``report.html`` of every result in ``out_dir`` (and ``out_dir/sweeps``); returns its path."""
    out = Path(out_dir)
    summaries = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    sweeps = [json.loads(p.read_text()) for p in sorted((out / "sweeps").glob("*.json"))]
    body = "\n".join(
        ["<h1>ballbot-fmi scenario report</h1>", _contents(summaries, sweeps)]
        + [_scenario_section(out, s, n) for n, s in enumerate(summaries)]
        + [_sweep_section(w, n) for n, w in enumerate(sweeps)]
    )
    path = out / "report.html"
    path.write_text(page_html("ballbot-fmi scenario report", body), encoding="utf-8")
    return path
