"""Metrics of a scenario run, computed from the recorded signals, and their expectations.

A metric is ``name = {fn = "...", ...arguments}`` in a scenario's ``[metrics]`` table; signals
are ``component.variable`` (a vector name stands for all its elements). Expectations in
``[expect]`` bound metrics: ``name = {min = ..., max = ...}``.
"""

from __future__ import annotations

import math

import numpy as np

from plant.so3 import rotation_angle

__all__ = ["METRICS", "compute_metrics", "check_expectations", "validate_metrics"]


def _cols(data, refs):
    return np.column_stack([data[r] for r in refs])


def _target(data, target, n):
    if target is None:
        return np.zeros(n)
    if isinstance(target, (int, float)):
        return np.full(n, float(target))
    if all(isinstance(x, (int, float)) for x in target):
        return np.asarray(target, dtype=float)
    return _cols(data, target)


def final(data, t, signal):
    """Last value of ``signal``."""
    return float(data[signal[0]][-1])


def minimum(data, t, signal):
    """Smallest value of ``signal`` (e.g. the minimum b3z)."""
    return float(np.min(data[signal[0]]))


def maximum(data, t, signal):
    """Largest value of ``signal``."""
    return float(np.max(data[signal[0]]))


def _window(t, after, before=math.inf):
    return (t >= after - 1e-12) & (t <= before + 1e-12)


def _max(values):
    return float(np.max(values)) if values.size else math.nan  # nan: an empty window


def max_abs(data, t, signals, after=0.0, before=math.inf):
    """Largest norm of the vector ``signals`` over ``after`` <= t <= ``before``."""
    return _max(np.linalg.norm(_cols(data, signals), axis=1)[_window(t, after, before)])


def max_error(data, t, signals, reference, after=0.0, before=math.inf):
    """Largest |x - reference| over ``after`` <= t <= ``before`` (reference: signals or numbers)."""
    x = _cols(data, signals)
    e = np.linalg.norm(x - _target(data, reference, x.shape[1]), axis=1)
    return _max(e[_window(t, after, before)])


def rotation_error(data, t, signals, reference, after=0.0, before=math.inf):
    """Largest rotation angle (rad) between two recorded rotation matrices over the window."""
    return _max(rotation_angles(data, signals, reference)[_window(t, after, before)])


def rotation_angles(data, signals, reference):
    """Angle (rad) of B^T A per sample, A and B the recorded matrices of ``signals`` and ``reference``."""
    A = _cols(data, signals).reshape(-1, 3, 3)
    B = _cols(data, reference).reshape(-1, 3, 3)
    return rotation_angle(np.einsum("kji,kjl->kil", B, A))


def max_increase(data, t, signal):
    """Largest increase of ``signal`` between two samples (<= 0 for a non-increasing signal)."""
    return float(np.max(np.diff(data[signal[0]]))) if len(t) > 1 else 0.0


def relative_drift(data, t, signal):
    """max |x(t) - x(0)| / |x(0)| (energy conservation)."""
    x = data[signal[0]]
    return float(np.max(np.abs(x - x[0])) / abs(x[0]))


def max_tilt(data, t, signal):
    """Largest tilt from upright (deg) from the b3z signal: acos(b3z)."""
    return float(np.degrees(np.arccos(np.clip(np.min(data[signal[0]]), -1.0, 1.0))))


def settling_time(data, t, signals, tol, target=None):
    """Earliest time after which |x - target| stays within ``tol`` (inf if it never settles)."""
    x = _cols(data, signals)
    err = np.linalg.norm(x - _target(data, target, x.shape[1]), axis=1)
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


def final_error(data, t, signals, target=None):
    """|x(T) - target| at the end of the run."""
    x = _cols(data, signals)
    r = _target(data, target, x.shape[1])
    return float(np.linalg.norm(x[-1] - (r[-1] if r.ndim == 2 else r)))


def rms_error(data, t, signals, reference=None, after=0.0, before=math.inf):
    """sqrt(mean |x - reference|^2) over the window ``after`` <= t <= ``before``."""
    x = _cols(data, signals)
    e = np.sum((x - _target(data, reference, x.shape[1])) ** 2, axis=1)[_window(t, after, before)]
    return float(np.sqrt(np.mean(e))) if e.size else math.nan


def control_effort(data, t, signals, after=0.0):
    """Integral of |u|^2 dt (trapezoidal) over t >= ``after``, e.g. over the motor torques."""
    keep = _window(t, after)
    u2, t = np.sum(_cols(data, signals)[keep] ** 2, axis=1), t[keep]
    return float(np.sum(0.5 * (u2[1:] + u2[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def ripple_power(data, t, signals, angles, switches, window=0.25, band=0.05, f_min=2.0):
    r"""Power (dB re 1 (rad/s)^2) of ``signals`` (the gyro) at the omni-wheel ripple frequencies:
    the mean over the frames of its spectrogram (:func:`scenarios.format.spectrum.spectrogram`, Hann
    frames of ``window`` s) of the power within ``band`` (relative) of each wheel's expected
    frequency :math:`n|\dot\varphi_j|/2\pi` (``angles``: the encoders, ``switches``: n), frames
    and wheels below ``f_min`` Hz left out (a wheel at rest has no ripple frequency); NaN if none is left."""
    from scenarios.format.spectrum import band_power, wheel_frequencies

    x, enc = _cols(data, signals), _cols(data, angles)
    p = band_power(t, x, wheel_frequencies(t, enc, switches), window, band, f_min)
    return 10.0 * math.log10(p) if p > 0.0 else math.nan


def mean(data, t, signal, after=0.0):
    """Mean of the scalar ``signal`` over t >= ``after``."""
    x = data[signal[0]][_window(t, after)]
    return float(np.mean(x)) if x.size else math.nan


def chi2_band_fraction(data, t, signal, dof, after=0.0):
    r"""Fraction of the samples after ``after`` with ``signal`` inside the two-sided 95 % band of
    the chi-square distribution with ``dof`` degrees of freedom, :math:`[\chi^2_{0.025},
    \chi^2_{0.975}]`: about 0.95 for the NEES of a consistent filter."""
    from scipy.stats import chi2

    x = data[signal[0]][_window(t, after)]
    lo, hi = chi2.ppf([0.025, 0.975], dof)
    return float(np.mean((x >= lo) & (x <= hi))) if x.size else math.nan


def end_time(data, t):
    """Time of the last recorded sample (where a stop_when condition ended the run)."""
    return float(t[-1])


def first_time_below(data, t, signal, value):
    """First time ``signal`` is below ``value`` (inf if never)."""
    idx = np.nonzero(data[signal[0]] < value)[0]
    return float(t[idx[0]]) if len(idx) else math.inf


def chatter(data, t, signals, after=0.0):
    r"""RMS of the sample-to-sample change of a vector signal over the recorded samples after
    ``after``: :math:`\sqrt{\operatorname{mean}_k \lVert u_{k+1} - u_k \rVert^2}`. For the
    motor torques, what a motor must follow from one sample to the next (0 for a smooth or a
    constant torque, about twice the amplitude for a torque that flips sign every sample)."""
    x = _cols(data, signals)[t >= after]
    return float(np.sqrt(np.mean(np.sum(np.diff(x, axis=0) ** 2, axis=1)))) if len(x) > 1 else math.nan


#: name -> (function, names of the signal arguments, unit of the value: ``{u}`` is the unit of
#: the first signal)
METRICS = {
    "final": (final, ("signal",), "{u}"),
    "min": (minimum, ("signal",), "{u}"),
    "max": (maximum, ("signal",), "{u}"),
    "max_abs": (max_abs, ("signals",), "{u}"),
    "relative_drift": (relative_drift, ("signal",), "1"),
    "max_error": (max_error, ("signals", "reference"), "{u}"),
    "rotation_error": (rotation_error, ("signals", "reference"), "rad"),
    "max_increase": (max_increase, ("signal",), "{u}"),
    "max_tilt": (max_tilt, ("signal",), "deg"),
    "settling_time": (settling_time, ("signals", "target"), "s"),
    "final_error": (final_error, ("signals", "target"), "{u}"),
    "rms_error": (rms_error, ("signals", "reference"), "{u}"),
    "control_effort": (control_effort, ("signals",), "({u})2.s"),
    "mean": (mean, ("signal",), "{u}"),
    "chi2_band_fraction": (chi2_band_fraction, ("signal",), "1"),
    "end_time": (end_time, (), "s"),
    "first_time_below": (first_time_below, ("signal",), "s"),
    "chatter": (chatter, ("signals",), "{u}"),
    "ripple_power": (ripple_power, ("signals", "angles"), "dB"),
}


def metric_unit(spec, unit_of):
    """Unit of a metric's value; ``unit_of(ref)`` gives the unit of a recorded signal reference."""
    _, sig_args, rule = METRICS[spec["fn"]]
    refs = next((refs for _, refs in _signal_args(spec, sig_args[:1])), None)
    return rule.format(u=unit_of(refs[0])) if "{u}" in rule else rule


def _signal_args(spec, arg_names):
    for a in arg_names:
        v = spec.get(a)
        if isinstance(v, str):
            yield a, [v]
        elif isinstance(v, list) and v and all(isinstance(x, str) for x in v):
            yield a, v


def validate_metrics(metrics, expect, resolve):
    """Check metric functions, their arguments and signals; ``resolve(ref)`` -> (comp, [names])."""
    for name, spec in metrics.items():
        _check_metric(name, spec, resolve)
    for name, bounds in expect.items():
        _check_expectation(name, bounds, metrics)


def _check_metric(name, spec, resolve):
    import inspect

    if not isinstance(spec, dict) or spec.get("fn") not in METRICS:
        raise ValueError(f"metric '{name}' needs fn = one of {', '.join(METRICS)}")
    fn, sig_args, _ = METRICS[spec["fn"]]
    params = inspect.signature(fn).parameters
    for a in spec:
        if a != "fn" and a not in params:
            raise ValueError(f"metric '{name}': {spec['fn']} takes no argument '{a}'")
    for a, p in list(params.items())[2:]:
        if p.default is inspect.Parameter.empty and a not in spec:
            raise ValueError(f"metric '{name}': {spec['fn']} needs argument '{a}'")
    for _, refs in _signal_args(spec, sig_args):
        for ref in refs:
            resolve(ref)


def _check_expectation(name, bounds, metrics):
    if name not in metrics:
        raise ValueError(f"expectation '{name}' names no metric of [metrics]")
    if not isinstance(bounds, dict) or not set(bounds) <= {"min", "max"} or not bounds:
        raise ValueError(f"expectation '{name}' must be a table with min and/or max")
    for k, v in bounds.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise ValueError(f"expectation '{name}': {k} must be a number, got {v!r}")


def compute_metrics(metrics, t, data, expand):
    """Evaluate every metric on the recorded ``data`` (name -> array); ``expand(ref)`` -> names."""
    out = {}
    for name, spec in metrics.items():
        fn, sig_args, _ = METRICS[spec["fn"]]
        kwargs = {k: v for k, v in spec.items() if k != "fn"}
        for a, refs in _signal_args(spec, sig_args):
            kwargs[a] = [n for ref in refs for n in expand(ref)]
        out[name] = fn(data, t, **kwargs)
    return out


def within(value, bounds):
    """True if ``value`` is a number meeting ``bounds`` ``{"min": ..., "max": ...}`` (either may
    be missing); a missing or NaN value meets none (scenario expectations, sweep success)."""
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        return False
    return (value >= bounds["min"] if "min" in bounds else True) and (
        value <= bounds["max"] if "max" in bounds else True
    )


def check_expectations(expect, values):
    """Return ``{name: {"value", "min", "max", "passed"}}`` for every expectation."""
    return {name: {"value": values[name], **b, "passed": within(values[name], b)} for name, b in expect.items()}
