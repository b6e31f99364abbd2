r"""A run in 3D: a self-contained HTML page that plays it, and a video of the same frames.

Every frame is one recorded row: the row nearest to each tick of the display rate (``fps``), so
the poses shown are the recorded ones, neither interpolated nor integrated. A robot is a
ballbot plant of the run (``robots`` in ``NAME.json``, scenarios.outputs.results.robots) whose ``R_b``,
``R_s`` and ``p`` are recorded (only ``R_b`` for the 3D pendulum, whose ball is held at the
origin). Its sphere is drawn centred at :math:`c = (p_1, p_2, r_s)` and turned by the recorded
sphere attitude, its body turned by the body attitude about the same centre (the body frame's
origin is the ball centre, its CoM at :math:`R_b (0, 0, l)`):

.. math:: x = c + R_s\, v_\mathrm{sphere}, \qquad x = c + R_b\, v_\mathrm{body}

for the fixed mesh vertices :math:`v` made here (sphere frame, body frame). The page's
script (``viewer.js``) applies exactly this to each frame; the video applies it in Python.

The page is plotly (plotly.js inline, from the plotly package): the 3D scene with the floor
and its grid, each robot (the sphere with an octant pattern that shows its rotation, the body
with a nose on its x axis, the heading), the ball's trace, the reference (``*.p_ref`` when
recorded: a set point or a path), and the planned robot where a controller's ``*.p_plan`` and
``*.R_b_plan`` are recorded (the TrajectoryController, docs/trajectory.md: its planned ball
position and body pose, drawn translucent beside the actual robot; the plan has no sphere
attitude, so its ball is drawn unturned); beside it the key signals (tilt, position, the recorded
torques ``*.tau``) with a time cursor; play/pause, a time slider, the playback speed and a
follow camera; the scene orbits with the mouse. It references nothing on the network.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenarios.outputs.results import read_results

__all__ = [
    "AnimationError",
    "Animation",
    "load_animation",
    "animation",
    "page_html",
    "write_page",
    "video_suffix",
    "write_video",
]

FPS = 30.0  # display rate (frames per second of simulated time at speed 1)
POSE = ("R_b", "R_s", "p")  # what a robot needs recorded
FOLLOW_SPAN = 5.0  # m: a floor wider than this starts with the follow camera
DIGITS = 6  # decimals of the poses in the page (1 um, 1e-6 of a rotation matrix element)
COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"]  # robot k (ball pattern, nose, trace)
VIEWER_JS = Path(__file__).with_name("viewer.js")


class AnimationError(ValueError):
    """A run that cannot be animated, with the run and the signal at fault in its message."""


@dataclass
class Robot:
    """One robot's frames: ``t`` (n,) the recorded times used, ``p`` (n, 2) m, ``R_b`` and ``R_s``
    (n, 9) row by row (``R[i,j]`` at ``3 (i-1) + (j-1)``), the sphere radius and CoM height (m)."""

    label: str
    r_s: float
    l: float
    t: np.ndarray
    p: np.ndarray
    R_b: np.ndarray
    R_s: np.ndarray


@dataclass
class Animation:
    """The frames of one run (and of the runs overlaid on it): frame times ``t`` (s) of the first
    run, robots, the reference position per frame (or None) and the torques per frame."""

    title: str
    t: np.ndarray
    robots: list
    ref: np.ndarray | None = None  # (n, 2) m
    torques: dict = field(default_factory=dict)  # label -> (n, k) N.m


def nearest_rows(t, times):
    """Index of the recorded time nearest to each of ``times`` (clipped to the record's ends;
    ``t`` increasing, at least two samples)."""
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    left = right - 1
    return np.where(np.abs(times - t[left]) <= np.abs(t[right] - times), left, right)


def frame_rows(t, fps):
    """Rows nearest to the display grid :math:`t_0 + k / \\mathrm{fps}`, each at most once, and
    the last row (where a run that fell ended)."""
    grid = np.arange(t[0], t[-1], 1.0 / fps)
    return np.unique(np.append(nearest_rows(t, grid), len(t) - 1))


def _matrix(result, ref):
    """The recorded columns of ``ref`` (a vector or matrix, elements in order) as an (n, k) array."""
    cols = result.expand(ref)
    return np.column_stack([result.data[c] for c in cols])


def _robot(name, result, summary, comp, rows, label):
    geometry = summary["robots"][comp]
    needed = ("R_b",) if geometry["held"] else POSE
    missing = [f"{comp}.{s}" for s in needed if not result.expand(f"{comp}.{s}")]
    if missing:
        raise AnimationError(
            f"{name}: {', '.join(missing)} not recorded; the animation needs {', '.join(needed)} of each plant: "
            f"add them to the scenario's record list and run it again"
        )
    R_b = _matrix(result, f"{comp}.R_b")[rows]
    if geometry["held"]:  # the 3D pendulum: the ball held at the origin, R_s = I
        p, R_s = np.zeros((len(rows), 2)), np.tile(np.eye(3).ravel(), (len(rows), 1))
    else:
        p, R_s = _matrix(result, f"{comp}.p")[rows], _matrix(result, f"{comp}.R_s")[rows]
    return Robot(label, geometry["r_s"], geometry["l"], result.t[rows], p, R_b, R_s)


def _robots(name, result, summary, rows, prefix=""):
    if "robots" not in summary:
        raise AnimationError(f"{name}.json names no plant (written by an older version): run '{name}' again")
    if not summary["robots"]:
        raise AnimationError(f"{name}: the run has no ballbot plant (no component with a body attitude R_b)")
    return [_robot(name, result, summary, c, rows, f"{prefix}{c}") for c in summary["robots"]]


def _planned(result, rows, like, prefix=""):
    """The planned robot of every controller whose ``p_plan`` and ``R_b_plan`` are recorded, with
    the geometry of the robot ``like`` and an unturned ball."""
    planners = dict.fromkeys(n.split(".")[0] for n in result.data if n.split("[")[0].endswith(".p_plan"))
    out = []
    for c in planners:
        if not result.expand(f"{c}.R_b_plan"):
            continue
        p, R_b = _matrix(result, f"{c}.p_plan")[rows], _matrix(result, f"{c}.R_b_plan")[rows]
        R_s = np.tile(np.eye(3).ravel(), (len(rows), 1))
        out.append(Robot(f"{prefix}{c} plan", like.r_s, like.l, like.t, p, R_b, R_s))
    return out


def _read(out_dir, name):
    try:
        result, summary = read_results(out_dir, name)
    except FileNotFoundError as e:
        raise AnimationError(str(e)) from None
    if len(result.t) < 2:  # an overlay too
        raise AnimationError(f"{name}: the run recorded {len(result.t)} row(s); an animation needs two")
    return result, summary


def _torques(result, rows, prefix=""):
    """Every recorded torque vector ``*.tau`` (N.m) at ``rows``."""
    vectors = dict.fromkeys(n.split("[")[0] for n in result.data if n.split("[")[0].endswith(".tau"))
    return {f"{prefix}{v}": _matrix(result, v)[rows] for v in vectors}


def load_animation(out_dir, name, overlays=(), fps=FPS):
    """The animation of run ``name`` in ``out_dir`` with the robots of the runs ``overlays`` at the
    same times (their rows nearest to each frame time, the last one held after their end)."""
    result, summary = _read(out_dir, name)
    return animation(name, result, summary, [(o, *_read(out_dir, o)) for o in overlays], fps)


def animation(name, result, summary, overlays=(), fps=FPS):
    """The animation of the run ``(name, result, summary)`` (scenarios.outputs.results.read_results) with
    the runs ``overlays``, each ``(name, result, summary)``."""
    if not (fps > 0 and math.isfinite(fps)):
        raise AnimationError(f"fps must be a positive number, got {fps}")
    if len(result.t) < 2:
        raise AnimationError(f"{name}: the run recorded {len(result.t)} row(s); an animation needs two")
    rows = frame_rows(result.t, fps)
    prefix = f"{name}: " if overlays else ""
    robots, torques = _robots(name, result, summary, rows, prefix), _torques(result, rows, prefix)
    for other, res2, sum2 in overlays:
        rows2 = nearest_rows(res2.t, result.t[rows])
        robots += _robots(other, res2, sum2, rows2, f"{other}: ")
        torques |= _torques(res2, rows2, f"{other}: ")
    robots += _planned(result, rows, robots[0], prefix)
    refs = [n.split("[")[0] for n in result.data if n.split("[")[0].endswith(".p_ref")]
    ref = _matrix(result, refs[0])[rows] if refs else None
    title = f"{name}{''.join(f' + {o[0]}' for o in overlays)}: {summary['description']}"
    return Animation(title, result.t[rows], robots, ref, torques)


# ---------------------------------------------------------------- meshes (sphere and body frames)


def sphere_mesh(r, n_lat=12, n_lon=24):
    """Vertices (m, 3) of a UV sphere of radius ``r`` (sphere frame), its triangles (k, 3) and a
    colour index (0/1) per triangle alternating by octant: the pattern shows the rotation."""
    lat = np.linspace(0.0, math.pi, n_lat + 1)
    lon = np.linspace(0.0, 2 * math.pi, n_lon, endpoint=False)
    th, ph = np.meshgrid(lat, lon, indexing="ij")
    v = r * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    idx = np.arange((n_lat + 1) * n_lon).reshape(n_lat + 1, n_lon)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    c, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    mid = v[faces].mean(axis=1)
    colour = (np.sum(mid < 0, axis=1) % 2).astype(int)
    return v, faces, colour


def body_mesh(r_s, l):
    """Vertices and triangles of the body (body frame, origin at the ball centre): a column of
    half width ``0.55 r_s`` from just above the ball to ``2 l`` (the CoM at ``l``), and a nose on
    its +x face near the top, the body's x axis (the heading); colour index 1 for the +x face and
    the nose."""
    a, z0, z1 = 0.55 * r_s, 1.05 * r_s, 2.0 * l
    box = np.array([[x, y, z] for z in (z0, z1) for y in (-a, a) for x in (-a, a)])
    box_faces = [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
    h = 0.25 * (z1 - z0)
    nose = np.array([[a, -0.6 * a, z1 - h], [a, 0.6 * a, z1 - h], [a, 0.0, z1], [a + 1.2 * a, 0.0, z1 - 0.3 * h]])
    nose_faces = [[8, 9, 10], [8, 11, 9], [9, 11, 10], [10, 11, 8]]
    v = np.concatenate([box, nose])
    front = [1 if set(f) <= {1, 3, 5, 7} else 0 for f in box_faces]  # the +x face, coloured like the nose
    return v, np.array(box_faces + nose_faces), np.array(front + [1] * len(nose_faces))


def place(R, c, v):
    """World coordinates :math:`x = c + R v` of local vertices ``v`` (m, 3); ``R`` row by row (9,)."""
    return c + v @ np.asarray(R).reshape(3, 3).T


def centre(robot, k):
    """Ball centre (3,) of frame ``k``: :math:`(p_1, p_2, r_s)`."""
    return np.array([robot.p[k, 0], robot.p[k, 1], robot.r_s])


def floor_extent(anim):
    """``(x0, x1, y0, y1)`` (m): every robot's path and the reference with a margin, at least 2 m wide."""
    pts = np.concatenate([r.p for r in anim.robots] + ([anim.ref] if anim.ref is not None else []))
    lo, hi = pts.min(axis=0) - 0.6, pts.max(axis=0) + 0.6
    mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1.0)
    return mid[0] - half[0], mid[0] + half[0], mid[1] - half[1], mid[1] + half[1]


def grid_step(span):
    """A round grid spacing (m) giving about ten lines over ``span``."""
    return next(s for s in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0) if span / s <= 12) if span <= 120 else 20.0


def grid_lines(extent):
    """The floor's grid as x, y line arrays separated by NaN (a gap), one line per grid step."""
    x0, x1, y0, y1 = extent
    step = grid_step(max(x1 - x0, y1 - y0))
    xs = np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step
    ys = np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step
    lx = [v for x in xs for v in (x, x, math.nan)] + [v for _ in ys for v in (x0, x1, math.nan)]
    ly = [v for _ in xs for v in (y0, y1, math.nan)] + [v for y in ys for v in (y, y, math.nan)]
    return np.array(lx), np.array(ly)


def tilt_deg(robot):
    """Tilt of the body axis from the vertical (deg) per frame: :math:`\\arccos(R_{b,33})`."""
    return np.degrees(np.arccos(np.clip(robot.R_b[:, 8], -1.0, 1.0)))


# ---------------------------------------------------------------- the page


def _round(a, digits=DIGITS):
    return np.round(np.asarray(a, dtype=float), digits).tolist()


def _mesh_trace(go, v, faces, colour, colours, name, opacity=1.0):
    return go.Mesh3d(
        x=v[:, 0].astype(np.float32),
        y=v[:, 1].astype(np.float32),
        z=v[:, 2].astype(np.float32),
        i=faces[:, 0].astype(np.int16),
        j=faces[:, 1].astype(np.int16),
        k=faces[:, 2].astype(np.int16),
        facecolor=[colours[c] for c in colour],
        flatshading=True,
        opacity=opacity,
        name=name,
        showlegend=True,
        hoverinfo="name",
        lighting={"ambient": 0.6, "diffuse": 0.7},
    )


def _robot_traces(go, robot, number):
    """Ball, body and trace of one robot at frame 0, and the local meshes the page moves."""
    col = COLOURS[number % len(COLOURS)]
    opacity = 1.0 if number == 0 else 0.75
    sv, sf, sc = sphere_mesh(robot.r_s)
    bv, bf, bc = body_mesh(robot.r_s, robot.l)
    c = centre(robot, 0)
    traces = [
        _mesh_trace(go, place(robot.R_s[0], c, sv), sf, sc, [col, "#f4f4f4"], f"{robot.label} ball", opacity),
        _mesh_trace(go, place(robot.R_b[0], c, bv), bf, bc, ["#9aa5b1", col], f"{robot.label} body", opacity),
        go.Scatter3d(
            x=robot.p[:1, 0],
            y=robot.p[:1, 1],
            z=[0.002],
            mode="lines",
            line={"color": col, "width": 4},
            name=f"{robot.label} trace",
        ),
    ]
    return traces, {"ball_mesh": _round(sv), "body_mesh": _round(bv)}


def _floor_traces(go, anim, extent):
    x0, x1, y0, y1 = extent
    lx, ly = grid_lines(extent)
    traces = [
        go.Mesh3d(
            x=[x0, x1, x1, x0],
            y=[y0, y0, y1, y1],
            z=[0, 0, 0, 0],
            i=[0, 0],
            j=[1, 2],
            k=[2, 3],
            color="#e9ecef",
            hoverinfo="skip",
            name="floor",
            showlegend=False,
        ),
        go.Scatter3d(
            x=lx,
            y=ly,
            z=np.full(len(lx), 0.001),
            mode="lines",
            line={"color": "#adb5bd", "width": 1},
            hoverinfo="skip",
            name="grid",
            showlegend=False,
        ),
    ]
    if anim.ref is not None:
        ref = anim.ref
        if np.ptp(ref, axis=0).max() > 1e-9:
            traces.append(
                go.Scatter3d(
                    x=ref[:, 0],
                    y=ref[:, 1],
                    z=np.full(len(ref), 0.003),
                    mode="lines",
                    line={"color": "#495057", "width": 3, "dash": "dash"},
                    name="reference path",
                )
            )
        traces.append(
            go.Scatter3d(
                x=ref[:1, 0],
                y=ref[:1, 1],
                z=[0.004],
                mode="markers",
                marker={"symbol": "x", "size": 6, "color": "#212529"},
                name="reference",
            )
        )
    return traces


def _scene(anim, extent):
    x0, x1, y0, y1 = extent
    z1 = 2.0 * max(r.l for r in anim.robots) + 0.2
    span = max(x1 - x0, y1 - y0, z1)
    axis = {"backgroundcolor": "#ffffff", "showbackground": False}
    return {
        "xaxis": {**axis, "title": {"text": "x [m]"}, "range": [x0, x1]},
        "yaxis": {**axis, "title": {"text": "y [m]"}, "range": [y0, y1]},
        "zaxis": {**axis, "title": {"text": "z [m]"}, "range": [0.0, z1]},
        "aspectmode": "manual",
        "aspectratio": {"x": (x1 - x0) / span, "y": (y1 - y0) / span, "z": z1 / span},
        "camera": {"eye": {"x": 1.3, "y": -1.3, "z": 0.7}},
        "uirevision": "keep",
    }


def scene_figure(anim):
    """The plotly 3D figure at frame 0 and what the page moves: per robot the trace indices of its
    ball, body and trace, and its local meshes; the index of the reference marker."""
    import plotly.graph_objects as go

    extent = floor_extent(anim)
    traces = _floor_traces(go, anim, extent)
    ref_marker = len(traces) - 1 if anim.ref is not None else None
    moving = []
    for number, robot in enumerate(anim.robots):
        first = len(traces)
        robot_traces, meshes = _robot_traces(go, robot, number)
        traces += robot_traces
        moving.append({"traces": {"ball": first, "body": first + 1, "trace": first + 2}, **meshes})
    layout = go.Layout(
        scene=_scene(anim, extent),
        margin={"l": 0, "r": 0, "t": 30, "b": 0},
        legend={"x": 0.0, "y": 1.0, "font": {"size": 10}},
        title={"text": anim.title, "font": {"size": 12}},
        uirevision="keep",
    )
    return go.Figure(traces, layout), moving, ref_marker


def typed(a):
    """A plotted array in plotly.js's typed-array form: float32 (7 digits), base64."""
    import base64

    return {"dtype": "f4", "bdata": base64.b64encode(np.asarray(a, dtype="<f4").tobytes()).decode()}


def line(x, y, name, row, **style):
    """A plotly.js line trace of ``y`` against ``x`` in the panel ``row`` (1 = top) of
    :func:`stacked_layout`."""
    axes = {} if row == 1 else {"xaxis": f"x{row}", "yaxis": f"y{row}"}
    return {"type": "scatter", "mode": "lines", "x": typed(x), "y": typed(y), "name": name, "line": style, **axes}


def stacked_layout(ylabels, xlabel, gap=0.06, **layout):
    """A plotly.js layout of panels one above the other (top first) sharing their x axis."""
    n = len(ylabels)
    height = (1.0 - gap * (n - 1)) / n
    axes = {}
    for row, ylabel in enumerate(ylabels, start=1):
        top = 1.0 - (row - 1) * (height + gap)
        suffix = "" if row == 1 else str(row)
        shared = {"matches": "x"} if row > 1 else {}
        axes[f"xaxis{suffix}"] = {"anchor": f"y{suffix}", "showticklabels": row == n, **shared}
        axes[f"yaxis{suffix}"] = {"anchor": f"x{suffix}", "domain": [top - height, top], "title": {"text": ylabel}}
    axes[f"xaxis{'' if n == 1 else n}"]["title"] = {"text": xlabel}
    return {**axes, **layout}


def signals_figure(anim):
    """Key signals at the frame times: tilt (deg), ball position (m), recorded torques (N.m), as a
    plotly.js figure with a time cursor (its first shape)."""
    t = anim.t
    data = []
    for number, r in enumerate(anim.robots):
        col = COLOURS[number % len(COLOURS)]
        data.append(line(t, tilt_deg(r), f"{r.label} tilt", 1, color=col))
        data += [
            line(t, r.p[:, e], f"{r.label} p[{e + 1}]", 2, color=col, dash=dash)
            for e, dash in ((0, "solid"), (1, "dot"))
        ]
    if anim.ref is not None:
        data += [line(t, anim.ref[:, e], f"p_ref[{e + 1}]", 2, color="#495057", dash="dash", width=1) for e in (0, 1)]
    for label, tau in anim.torques.items():
        data += [line(t, tau[:, e], f"{label}[{e + 1}]", 3, width=1) for e in range(tau.shape[1])]
    cursor = {"type": "line", "xref": "x", "yref": "paper", "x0": t[0], "x1": t[0], "y0": 0, "y1": 1,
              "line": {"color": "#212529", "width": 1}}  # fmt: skip
    layout = stacked_layout(
        ["tilt [deg]", "p [m]", "tau [N.m]"][: 3 if anim.torques else 2],
        "time [s]",
        margin={"l": 50, "r": 10, "t": 10, "b": 40},
        legend={"font": {"size": 9}},
        shapes=[cursor],
        hovermode="x unified",
    )
    return {"data": data, "layout": layout}


def _figure_json(fig):
    return json.loads(fig.to_json())


def animation_data(anim):
    """The JSON the page embeds: frame times, each robot's frames and meshes, the two figures."""
    scene, moving, ref_marker = scene_figure(anim)
    robots = [
        {
            "label": r.label,
            "r_s": r.r_s,
            "t": _round(r.t),
            "p": _round(r.p),
            "R_b": _round(r.R_b),
            "R_s": _round(r.R_s),
            **m,
        }
        for r, m in zip(anim.robots, moving, strict=True)
    ]
    x0, x1, y0, y1 = floor_extent(anim)
    return {
        "title": anim.title,
        "follow": bool(max(x1 - x0, y1 - y0) > FOLLOW_SPAN),  # the camera follows on a large floor
        "t": _round(anim.t),
        "robots": robots,
        "ref": None if anim.ref is None else {"trace": ref_marker, "p": _round(anim.ref)},
        "scene": _figure_json(scene),
        "signals": signals_figure(anim),
    }


def script_json(data):
    """JSON for a ``<script type="application/json">`` element (no ``</`` inside)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def plotly_js():
    """plotly.js of the installed plotly package (inlined once per page)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


PAGE_STYLE = """
body { font-family: sans-serif; margin: 0.5em 1em; color: #212529; }
.ballbot-anim { display: grid; grid-template-columns: 3fr 2fr; grid-template-rows: 70vh auto; gap: 0.3em; }
.ballbot-anim .view, .ballbot-anim .signals { min-height: 420px; }
.ballbot-anim .controls { grid-column: 1 / 3; display: flex; gap: 0.8em; align-items: center; }
.ballbot-anim .slider { flex: 1; }
.ballbot-anim .clock { font-family: monospace; white-space: pre; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ced4da; padding: 2px 6px; }
.fail { color: #c92a2a; font-weight: bold; } .pass { color: #2b8a3e; }
.plot { min-height: 300px; } section { border-top: 1px solid #dee2e6; margin-top: 1.5em; }
"""


def viewer_html(data, element_id, lazy=False):
    """The viewer's elements and its data; ``lazy``: drawn when its button is pressed (a report
    holds many, and a browser allows a few WebGL contexts at a time)."""
    button = f'<button class="load" data-for="{element_id}">show the 3D animation</button>' if lazy else ""
    return f"""{button}<div class="ballbot-anim" id="{element_id}"{" hidden" if lazy else ""}>
<div class="view"></div><div class="signals"></div>
<div class="controls"><button class="play">play</button>
<input class="slider" type="range" min="0" max="{len(data["t"]) - 1}" value="0" step="1" aria-label="time">
<label>speed <select class="speed">{"".join(f'<option value="{s}"{" selected" if s == 1 else ""}>{s}x</option>' for s in (0.1, 0.25, 0.5, 1, 2, 4))}</select></label>
<label><input class="follow" type="checkbox"{" checked" if data["follow"] else ""}> follow</label><span class="clock"></span></div>
</div>
<script type="application/json" class="ballbot-data" data-for="{element_id}">{script_json(data)}</script>"""  # noqa: E501


def page_html(title, body):
    """A whole self-contained page: plotly.js and viewer.js inline, ``body``, nothing fetched."""
    from html import escape

    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>
<style>{PAGE_STYLE}</style>
<script>{plotly_js()}</script>
</head><body>
{body}
<script>{VIEWER_JS.read_text()}</script>
</body></html>
"""


def page_text(anim):
    """The animation's whole offline page (HTML)."""
    from html import escape

    body = f"<h1>{escape(anim.title)}</h1>\n" + viewer_html(animation_data(anim), "animation")
    return page_html(anim.title, body)


def write_page(anim, path):
    """Write the animation page ``path`` (HTML); returns the path."""
    path = Path(path)
    path.write_text(page_text(anim), encoding="utf-8")
    return path


# ---------------------------------------------------------------- the video


VIDEO_SIZE = {".mp4": (9.6, 7.2), ".gif": (4.8, 3.6)}  # inches at 100 dpi: 960 x 720, 480 x 360 pixels


def _video_axes(fig, anim):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: F401 (registers the 3d projection)

    ax = fig.add_subplot(projection="3d")
    extent = floor_extent(anim)
    x0, x1, y0, y1 = extent
    z1 = 2.0 * max(r.l for r in anim.robots) + 0.2
    ax.set(xlim=(x0, x1), ylim=(y0, y1), zlim=(0, z1), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect((x1 - x0, y1 - y0, z1))
    lx, ly = grid_lines(extent)
    ax.plot(lx, ly, np.zeros(len(lx)), color="#adb5bd", lw=0.5)
    if anim.ref is not None:
        ax.plot(anim.ref[:, 0], anim.ref[:, 1], np.zeros(len(anim.ref)), "--", color="#495057", lw=1)
    ax.view_init(elev=25, azim=-45)
    return ax


def _video_robot(ax, robot, number):
    """The artists of one robot and a function that moves them to frame k."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    col = COLOURS[number % len(COLOURS)]
    sv, sf, sc = sphere_mesh(robot.r_s)
    bv, bf, bc = body_mesh(robot.r_s, robot.l)
    ball = Poly3DCollection([], facecolors=[[col, "#f4f4f4"][c] for c in sc], edgecolor="none", linewidths=0)
    body = Poly3DCollection([], facecolors=[["#9aa5b1", col][c] for c in bc], edgecolor="none", linewidths=0)
    ax.add_collection3d(ball)
    ax.add_collection3d(body)
    (trace,) = ax.plot([], [], [], color=col, lw=1.5, label=robot.label)

    def move(k):
        c = centre(robot, k)
        ball.set_verts(place(robot.R_s[k], c, sv)[sf])
        body.set_verts(place(robot.R_b[k], c, bv)[bf])
        trace.set_data_3d(robot.p[: k + 1, 0], robot.p[: k + 1, 1], np.zeros(k + 1))

    return move


def _writer(path, fps):
    import imageio.v2 as imageio

    if path.suffix.lower() == ".gif":
        return imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    return imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=16)


def video_suffix(path):
    """The video format of ``path`` (its extension), ``AnimationError`` unless .mp4 or .gif."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SIZE:
        raise AnimationError(f"video {path}: the format is given by the extension, .mp4 or .gif")
    return suffix


def write_video(anim, path, fps=FPS):
    """Write the frames as a video (``.mp4`` through imageio-ffmpeg, ``.gif`` through Pillow), one
    video frame per animation frame at ``fps``; returns the path."""
    path = Path(path)
    suffix = video_suffix(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=VIDEO_SIZE[suffix], dpi=100)
    ax = _video_axes(fig, anim)
    movers = [_video_robot(ax, r, n) for n, r in enumerate(anim.robots)]
    ax.legend(loc="upper left", fontsize=7)
    title = ax.set_title("", fontsize=9)
    try:
        with _writer(path, fps) as writer:
            for k, t in enumerate(anim.t):
                for move in movers:
                    move(k)
                title.set_text(f"{anim.title[:80]}\nt = {t:.2f} s")
                fig.canvas.draw()
                writer.append_data(np.asarray(fig.canvas.buffer_rgba())[..., :3])
    finally:
        plt.close(fig)
    return path
