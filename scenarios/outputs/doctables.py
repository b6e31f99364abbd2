"""Tables of numbers in the docs, written from runs (``ballbot docs``), never typed by hand.

A table is a list of rows, each a scenario run with ``--set``-style overrides, and a list of
columns, each a metric of that run with its format; the unit in the header comes from the
metric (scenarios.format.metrics.metric_unit). In a Markdown file the table sits between

    <!-- table: NAME (ballbot docs) -->
    ...
    <!-- end table: NAME -->

``ballbot docs`` rewrites every table from fresh runs; ``ballbot docs --check`` only compares
and names the stale ones (tests/test_docs.py runs the same comparison).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import tomllib

from controller.trajectory import TrackingWeights
from plant import PARAMETER_SETS
from scenarios.engine.master import run
from scenarios.format.metrics import metric_unit
from scenarios.format.scenario import SCENARIO_DIR, load_scenario
from scenarios.outputs.results import ENDED_EARLY, evaluate

DOCS = Path(__file__).resolve().parents[2] / "docs"


@dataclass(frozen=True)
class Table:
    """Rows ``(label, scenario, overrides)``, columns ``(title, metric, format)``; a metric may be
    a function ``(status, values) -> str`` (then the title carries no unit). A run that ended
    early (an FMU error, an interrupt) is refused unless every column is such a function, which
    then says how a failed run shows."""

    doc: str
    first: str  # title of the label column
    rows: tuple
    columns: tuple


def _balances(status, values):
    return "yes" if status != "error" and values["min_b3z"] > 0.5 else "**no**"


BIAS = {"plant.gyro_bias": [0.0175, -0.0122, 0.0087]}  # (1, -0.7, 0.5) deg/s
CLEAN = {
    "plant.gyro_bias": [0.0, 0.0, 0.0],
    "plant.tau_max": 0.0,
    "plant.ripple_amplitude": 0.0,
    "plant.enc_quantum": 0.0,
    "ctrl.delay": 0,
    "obs.bias_from_first_sample": False,
}
QUANTUM = {"plant.enc_quantum": 2 * math.pi / 2048}
HARSH = {
    **BIAS,
    **QUANTUM,
    "plant.tau_max": 1.0,
    "plant.ripple_amplitude": 1.5,
    "ctrl.delay": 1,
    "obs.bias_from_first_sample": True,
}
ROBOT = {
    **BIAS,
    **QUANTUM,
    "plant.tau_max": 3.0,
    "plant.ripple_amplitude": 0.3,
    "ctrl.delay": 1,
    "obs.bias_from_first_sample": True,
}


def _or_dash(metric, fmt):
    """A column of ``metric`` that shows a dash for a run without it (a scenario that falls
    states no settling metrics) or where it has no value (a window the run did not reach)."""
    return lambda status, values: format(values[metric], fmt) if not math.isnan(values.get(metric, math.nan)) else "—"


def _if_balanced(metric, fmt):
    """A column of ``metric`` that shows a dash for a run that falls: after the fall the body
    lies on the floor and its numbers amplify differences of one rounding step."""
    return lambda status, values: format(values[metric], fmt) if _balances(status, values) == "yes" else "—"


def _robust_tuning():
    """The tracking weights of circle-planned-uncertain, as overrides (read from the scenario)."""
    ctrl = tomllib.loads((SCENARIO_DIR / "circle-planned-uncertain.toml").read_text())["components"]["ctrl"]
    return {f"ctrl.{k}": v for k, v in ctrl["parameters"].items() if k in TrackingWeights.__dataclass_fields__}


#: the plant of uncertain-adaptive-* set back to the Table 5-1 nominal robot
NOMINAL_PLANT = {
    f"plant.{name}": list(getattr(PARAMETER_SETS["table5-1-nominal"], name))
    if name == "j_b"
    else getattr(PARAMETER_SETS["table5-1-nominal"], name)
    for name in ("m_s", "m_b", "j_s", "j_b", "l")
}


#: station-ekf-noisy without sensor noise or the random torque, the ball spinning at the start (the observers start
#: from omega_s = 0); the EKF reads the now continuous encoders as such
NOISE_FREE = {
    "plant.gyro_noise": 0.0,
    "plant.acc_noise": 0.0,
    "plant.mag_noise": 0.0,
    "plant.enc_quantum": 0.0,
    "plant.omega_s0": [0.3, -0.2, 0.1],
    "push.amplitude": [0.0, 0.0, 0.0],
    "ekf.enc_quantum": 0.0,
}

#: the EKF tables' columns: the three observers' errors on the same readings, and the consistency statistics
EKF_RMS = (
    ("EKF attitude rms after 3 s", "ekf_attitude_error_rms_after_3s", ".2e"),
    ("geometric attitude rms", "geo_attitude_error_rms_after_3s", ".2e"),
    ("Kalman attitude rms", "kf_attitude_error_rms_after_3s", ".2e"),
    ("EKF rate rms", "ekf_rate_error_rms_after_3s", ".2e"),
    ("geometric rate rms", "geo_rate_error_rms_after_3s", ".2e"),
    ("Kalman rate rms", "kf_rate_error_rms_after_3s", ".2e"),
)
EKF_CONSISTENCY = (
    ("NEES mean (9 expected)", "nees_mean", ".2f"),
    ("NEES in its 95 % band (0.95 expected)", "nees_in_band", ".3f"),
    ("NIS mean", "nis_mean", ".2f"),
    ("NIS degrees of freedom, mean", "nis_dof_mean", ".2f"),
)


def _robot(label, changes):
    return label, "linear-robot-like", {**CLEAN, **changes}


TABLES = {
    "linear-results": Table(
        "linear.md",
        "scenario",
        (
            ("linear-balance (5° start)", "linear-balance", {}),
            ("linear-station (5°, rates, 0.36 m unknown offset)", "linear-station", {}),
            ("linear-push (−5 N·m for 0.2 s)", "linear-push", {}),
        ),
        (
            ("max tilt", "max_tilt", ".2f"),
            ("attitude estimate error, max after 1 s", "attitude_estimate_error_max_after_1s", ".3f"),
            ("attitude estimate error, rms", "attitude_estimate_error_rms", ".3f"),
            ("final position", "final_position", ".3f"),
            ("position estimate error", "position_estimate_error_final", ".3f"),
        ),
    ),
    "pipelines": Table(
        "linear.md",
        "pipeline (observer + controller)",
        (
            ("perfect state + sliding mode S² (station-smc-s2)", "station-smc-s2", {}),
            ("geometric observer + sliding mode S² (station-observer)", "station-observer", {}),
            ("Kalman + LQR (linear-station)", "linear-station", {}),
            ("perfect state + LQR (combo-perfect-lqr)", "combo-perfect-lqr", {}),
            ("geometric observer + LQR (combo-geometric-lqr)", "combo-geometric-lqr", {}),
            ("error-state EKF + LQR (combo-ekf-lqr)", "combo-ekf-lqr", {}),
            ("error-state EKF + sliding mode S² (station-ekf-noisy, 30° start)", "station-ekf-noisy", {}),
            ("Kalman + sliding mode S² at 200 Hz (combo-kalman-geometric)", "combo-kalman-geometric", {}),
        ),
        (("max tilt", "max_tilt", ".2f"), ("torque chatter", "chatter", ".3f"), ("effort", "effort", ".3g")),
    ),
    "adaptive": Table(
        "adaptive.md",
        "controller, robot (scenario)",
        (
            ("computed torque SO(3), nominal (attitude-ct-so3)", "attitude-ct-so3", {}),
            ("adaptive SO(3), nominal (uncertain-adaptive-so3, plant reset)", "uncertain-adaptive-so3", NOMINAL_PLANT),
            (
                "adaptive SO(3), nominal, no dead zone (the same, ctrl.deadzone = 0)",
                "uncertain-adaptive-so3",
                {**NOMINAL_PLANT, "ctrl.deadzone": 0.0},
            ),
            ("computed torque S², nominal (attitude-ct-s2)", "attitude-ct-s2", {}),
            ("adaptive S², nominal (uncertain-adaptive-s2, plant reset)", "uncertain-adaptive-s2", NOMINAL_PLANT),
            ("computed torque SO(3), alternative (uncertain-ct-so3)", "uncertain-ct-so3", {}),
            ("adaptive SO(3), alternative (uncertain-adaptive-so3)", "uncertain-adaptive-so3", {}),
            ("adaptive S², alternative (uncertain-adaptive-s2)", "uncertain-adaptive-s2", {}),
        ),
        (
            ("balances", _balances, ""),
            ("min b3z", "min_b3z", ".3f"),
            ("φ < 1e-4 from [s]", _or_dash("t_converged", ".2f"), ""),
            ("φ < 1e-3 from [s]", _or_dash("t_phi_1e-3", ".2f"), ""),
            ("final φ", _or_dash("final_V1", ".1e"), ""),
            ("max torque [N.m]", _or_dash("max_torque", ".1f"), ""),
            ("effort [N2.m2.s]", _or_dash("effort", ".0f"), ""),
            ("final m_b estimate [kg]", _or_dash("final_m_b_hat", ".2f"), ""),
            ("final l estimate [m]", _or_dash("final_l_hat", ".3f"), ""),
            ("max residual [rad/s2]", _or_dash("max_residual", ".1e"), ""),
        ),
    ),
    "ekf": Table(
        "observer.md",
        "readings (station-ekf-noisy)",
        (
            ("noisy (seed 7)", "station-ekf-noisy", {}),
            ("noise-free, the ball spinning at 0.37 rad/s at the start", "station-ekf-noisy", NOISE_FREE),
        ),
        EKF_RMS
        + (
            ("EKF sphere-rate rms", "ekf_sphere_rate_error_rms_after_3s", ".2e"),
            ("geometric sphere-rate rms", "geo_sphere_rate_error_rms_after_3s", ".2e"),
            ("EKF attitude max after 8 s", "ekf_attitude_error_max_after_8s", ".1e"),
            ("EKF rate max after 8 s", "ekf_rate_error_max_after_8s", ".1e"),
            ("EKF sphere-rate max after 8 s", "ekf_sphere_rate_error_max_after_8s", ".1e"),
            ("geometric attitude max after 8 s", "geo_attitude_error_max_after_8s", ".1e"),
        )
        + EKF_CONSISTENCY,
    ),
    "ekf-seeds": Table(
        "observer.md",
        "noise seed (station-ekf-noisy)",
        tuple((str(seed), "station-ekf-noisy", {"plant.seed": seed, "push.seed": seed}) for seed in (1, 2, 3, 4, 5)),
        EKF_RMS + EKF_CONSISTENCY,
    ),
    "ekf-tuning": Table(
        "observer.md",
        "EKF noise model, plant (station-ekf-noisy)",
        (
            (
                "as shipped: the random torque modelled (dist_std = 0.1 N·m), encoders read at count changes",
                "station-ekf-noisy",
                {},
            ),
            (
                "encoders as white noise of one quantum (enc_quantum = 0, enc_std = 2π/2048)",
                "station-ekf-noisy",
                {"ekf.enc_quantum": 0.0, "ekf.enc_std": 2 * math.pi / 2048},
            ),
            (
                "the random torque not modelled: dist_std = 0, q = 1e-6 rad²/s³ instead",
                "station-ekf-noisy",
                {"ekf.dist_std": 0.0, "ekf.q_omega_b": 1e-6, "ekf.q_omega_s": 1e-6},
            ),
            (
                "the plant without the random torque, the filter as shipped",
                "station-ekf-noisy",
                {"push.amplitude": [0.0, 0.0, 0.0]},
            ),
        ),
        EKF_RMS + (("EKF sphere-rate rms", "ekf_sphere_rate_error_rms_after_3s", ".2e"),) + EKF_CONSISTENCY,
    ),
    "robot-like": Table(
        "linear.md",
        "imperfection",
        (
            _robot("noise only", {}),
            _robot("gyro bias, not removed", BIAS),
            _robot("gyro bias, removed with the first sample", {**BIAS, "obs.bias_from_first_sample": True}),
            _robot("encoder quantisation (2048/rev)", QUANTUM),
            _robot("one sample of delay", {"ctrl.delay": 1}),
            _robot("torque limit 3 N.m", {"plant.tau_max": 3.0}),
            _robot("ripple 0.3 N.m", {"plant.ripple_amplitude": 0.3}),
            _robot("all of the above (linear-robot-like)", ROBOT),
            _robot("ripple 1.5 N.m", {"plant.ripple_amplitude": 1.5}),
            _robot("gyro bias 5 dps, not removed", {"plant.gyro_bias": [5 * b for b in BIAS["plant.gyro_bias"]]}),
            _robot("all, with ripple 1.5 N.m and torque limit 1 N.m", HARSH),
            _robot("fix: the same without the sample of delay", {**HARSH, "ctrl.delay": 0}),
            _robot("fix: the same with filter and LQR at 1 kHz", {**HARSH, "obs.period": 0.001, "ctrl.period": 0.001}),
            _robot("fix: the same with a 3 N.m motor limit", {**HARSH, "plant.tau_max": 3.0}),
            _robot("fix: the same with single-row wheels (no ripple)", {**HARSH, "plant.ripple_amplitude": 0.0}),
            (
                "all of the above, ripple 1.5 N.m, a phase per wheel, not cancelled (linear-robot-like-ripple, "
                "canc.cancel = false)",
                "linear-robot-like-ripple",
                {"canc.cancel": False},
            ),
            ("fix: the same, the ripple cancelled (linear-robot-like-ripple)", "linear-robot-like-ripple", {}),
            (
                "the same without ripple, the canceller on",
                "linear-robot-like-ripple",
                {"plant.ripple_amplitude": 0.0},
            ),
        ),
        (
            ("balances", _balances, ""),
            ("max tilt [deg]", _if_balanced("max_tilt", ".2f"), ""),
            ("final position [m]", _if_balanced("final_position", ".3f"), ""),
            ("position estimate error [m]", _if_balanced("position_estimate_error_final", ".3f"), ""),
            ("effort [(N.m)2.s]", _if_balanced("effort", ".3g"), ""),
        ),
    ),
    "ripple": Table(
        "ripple.md",
        "scenario, ripple, canceller",
        tuple(
            (f"{name}: {label}", name, overrides)
            for name in ("station-smc-s2-ripple", "circle-ripple", "linear-robot-like-ripple")
            for label, overrides in (
                (
                    "no ripple, estimating only (the plant without the canceller)",
                    {"plant.ripple_amplitude": 0.0, "canc.cancel": False},
                ),
                ("no ripple, cancelling", {"plant.ripple_amplitude": 0.0}),
                ("1.5 N.m, estimating only", {"canc.cancel": False}),
                ("1.5 N.m, cancelling", {}),
            )
        ),
        (
            ("balances", _balances, ""),
            ("max tilt [deg]", _if_balanced("max_tilt", ".2f"), ""),
            ("effort [(N.m)2.s]", _if_balanced("effort", ".4g"), ""),
            ("effort after 1 s [(N.m)2.s]", _if_balanced("effort_after_1s", ".4g"), ""),
            ("gyro power at the ripple frequencies [dB]", _or_dash("gyro_ripple_power", ".1f"), ""),
        ),
    ),
    "trajectory": Table(
        "trajectory.md",
        "path, planner (scenario)",
        (
            ("circle, unknown friction: thesis planner (circle)", "circle", {}),
            ("circle, unknown friction: planned (circle-planned)", "circle-planned", {}),
            (
                "circle, unknown friction: planned, robust tuning (circle-planned, k_* of circle-planned-uncertain)",
                "circle-planned",
                _robust_tuning(),
            ),
            ("circle, no friction: thesis planner (circle-frictionless)", "circle-frictionless", {}),
            ("circle, no friction: planned (circle-planned-frictionless)", "circle-planned-frictionless", {}),
            ("figure-eight, no friction: thesis planner (figure8)", "figure8", {}),
            ("figure-eight, no friction: planned (figure8-planned)", "figure8-planned", {}),
            ("triangle, unknown friction: thesis planner (triangle)", "triangle", {}),
            ("triangle, unknown friction: planned (triangle-planned)", "triangle-planned", {}),
            ("to (1, 1) m, unknown friction: thesis planner (p2p-1-1-upright)", "p2p-1-1-upright", {}),
            ("to (1, 1) m, known friction: planned (p2p-1-1-planned)", "p2p-1-1-planned", {}),
            (
                "to (1, 1) m, unknown friction: planned (p2p-1-1-planned, ctrl.use_friction = false)",
                "p2p-1-1-planned",
                {"ctrl.use_friction": False},
            ),
            ("circle, m_b and l 20 % high: planned (circle-planned-mismatch)", "circle-planned-mismatch", {}),
            (
                "circle, alternative robot: planned, robust tuning (circle-planned-uncertain)",
                "circle-planned-uncertain",
                {},
            ),
            (
                "circle, alternative robot: planned, default tuning (circle-planned-uncertain, TrackingWeights())",
                "circle-planned-uncertain",
                {f"ctrl.{k}": v for k, v in asdict(TrackingWeights()).items()},
            ),
            (
                "circle, noisy sensors, geometric observer: planned (circle-planned-observer-noisy)",
                "circle-planned-observer-noisy",
                {},
            ),
        ),
        (
            (
                "upright",
                lambda status, values: "yes" if status != "error" and values["max_tilt"] < 90.0 else "**no**",
                "",
            ),
            ("RMS error [m]", _or_dash("rms_error", ".3g"), ""),
            ("RMS error after 5 s [m]", _or_dash("rms_error_after_5s", ".3g"), ""),
            ("max error from 3 s on, to (1, 1) m [m]", _or_dash("arrival_error", ".3g"), ""),
            ("max tilt [deg]", _or_dash("max_tilt", ".1f"), ""),
            ("torque chatter [N.m]", _or_dash("chatter", ".3f"), ""),
        ),
    ),
}


def fresh_run(fmu_dir, scenario, overrides):
    """A run of the shipped ``scenario`` with ``--set``-style ``overrides`` -> RunResult."""
    return run(load_scenario(SCENARIO_DIR / f"{scenario}.toml", fmu_dir, overrides))


def render(name, fmu_dir, runner=fresh_run):
    """The Markdown of table ``name`` from runs of its rows, ``runner(fmu_dir, scenario,
    overrides)`` (a fresh run each; the tests pass their session's runs of the same rows)."""
    table = TABLES[name]
    runs = []
    for label, scenario, overrides in table.rows:
        result = runner(fmu_dir, scenario, overrides)
        if result.status in ENDED_EARLY and not all(callable(metric) for _, metric, _ in table.columns):
            raise RuntimeError(f"table '{name}', row '{label}': the run ended with {result.status}: {result.message}")
        runs.append((label, result.scenario, result.status, evaluate(result)[0]))
    sc0 = runs[0][1]
    header = [table.first] + [
        title if callable(metric) else f"{title} [{metric_unit(sc0.metrics[metric], sc0.unit)}]"
        for title, metric, _ in table.columns
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, _, status, values in runs:
        cells = [
            metric(status, values) if callable(metric) else format(values[metric], fmt)
            for _, metric, fmt in table.columns
        ]
        lines.append("| " + " | ".join([label, *cells]) + " |")
    return "\n".join(lines)


def _pattern(name, command="ballbot docs"):
    return re.compile(
        rf"(<!-- table: {re.escape(name)} \({re.escape(command)}\) -->\n)(.*?)"
        rf"(\n<!-- end table: {re.escape(name)} -->)",
        re.S,
    )


def current(name):
    """The table ``name`` as it stands in its doc (None if its markers are missing)."""
    m = _pattern(name).search((DOCS / TABLES[name].doc).read_text())
    return m.group(2) if m else None


def update(fmu_dir, check=False, names=None, runner=fresh_run):
    """Render every table (or ``names``) with ``runner`` (as :func:`render`); write the stale ones
    into their docs unless ``check``. Returns the names of the tables that were stale."""
    stale = []
    for name in names or TABLES:
        text = render(name, fmu_dir, runner)
        if current(name) == text:
            continue
        stale.append(name)
        if not check:
            path = DOCS / TABLES[name].doc
            doc = path.read_text()
            if current(name) is None:
                raise ValueError(f"{path} has no markers for table '{name}'")
            path.write_text(_pattern(name).sub(lambda m, text=text: m.group(1) + text + m.group(3), doc))
    return stale


#: tables written by a command of their own: name -> (doc, command)
BLOCKS = {"tune-smc-s2": ("sweeps.md", "ballbot tune tune-smc-s2 --docs")}


def current_block(name):
    """The table ``name`` of :data:`BLOCKS` as it stands in its doc (None without its markers)."""
    m = _pattern(name, BLOCKS[name][1]).search((DOCS / BLOCKS[name][0]).read_text())
    return m.group(2) if m else None


def write_block(name, source):
    """Put the table in the file ``source`` (a command's output) into its doc; returns the doc."""
    path = DOCS / BLOCKS[name][0]
    text = Path(source).read_text().rstrip("\n")
    if current_block(name) is None:
        raise ValueError(f"{path} has no markers for table '{name}' ({BLOCKS[name][1]})")
    path.write_text(_pattern(name, BLOCKS[name][1]).sub(lambda m: m.group(1) + text + m.group(3), path.read_text()))
    return path


def shipped_gains(name):
    """The parameter-set file of the gains the study ``name`` of :data:`BLOCKS` found (shipped
    scenarios name it: scenarios/catalogue/gains/NAME.toml)."""
    return SCENARIO_DIR / "gains" / f"{name}.toml"


def ship_study(name, folder):
    """Put the study ``name``'s table (``folder/NAME.md``, its output) into its doc and its best
    gains (``folder/NAME.toml``) where shipped scenarios name them; returns the two paths."""
    import shutil

    return write_block(name, Path(folder) / f"{name}.md"), shutil.copyfile(
        Path(folder) / f"{name}.toml", shipped_gains(name)
    )


def update_blocks(fmu_dir, check=False, workers=None):
    """Run each study of :data:`BLOCKS` afresh (in a temporary folder) and compare its table with
    its doc's and its best gains with the shipped file; unless ``check``, write the stale ones.
    Returns the names of the stale ones."""
    import tempfile

    from scenarios.studies.tuning import tune

    stale = []
    for name in BLOCKS:
        with tempfile.TemporaryDirectory() as out:
            tune(name, out=out, workers=workers, fmus=fmu_dir)
            folder = Path(out) / "tune"
            table, gains = (folder / f"{name}.md").read_text().rstrip("\n"), folder / f"{name}.toml"
            if table == current_block(name) and gains.read_text() == shipped_gains(name).read_text():
                continue
            stale.append(name)
            if not check:
                ship_study(name, folder)
    return stale


def table_rows(name):
    """``{first cell: [the other cells]}`` of a table in the docs (a :data:`TABLES` or :data:`BLOCKS`
    name): the figures the docs state, for a notebook or a test to compare a run with."""
    text = current_block(name) if name in BLOCKS else current(name)
    if text is None:
        raise KeyError(f"no table '{name}' in the docs")
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines() if line.startswith("|")
    ]
    return {r[0]: r[1:] for r in rows if not set(r[0]) <= set("-")}
