"""The trajectory planner and its tracker (controller/trajectory.py, docs/trajectory.md): the plan
obeys the dynamics of an independent (Newton-Euler) model, the reference blend and the
figure-eight are what their formulas say, the tracker acts on the documented error and stabilises
the plan, and bad parameters are refused."""

import ctypes
import math

import numpy as np
import pytest
from conftest import ref_params
from reference_models import newton_euler_accelerations, skew

from controller._core import CTrajParams, lib
from controller.reference import Reference
from controller.trajectory import PlanParams, TrackingWeights, TrajectoryController, plan_trajectory, traj_struct
from plant import BallbotModel, BallbotParams
from plant._core import ST_SATURATED
from plant.so3 import exp_so3

CIRCLE = Reference(kind="circle", radius=2.0, rate=2 * math.pi / 5)  # (5-78), as scenarios/catalogue/circle.toml


@pytest.fixture(scope="module")
def circle_plan():
    """An 8 s plan onto the circle from upright at rest at the origin (5 s lead-in)."""
    model = BallbotModel(BallbotParams())
    c = traj_struct(CIRCLE, PlanParams(lead_in=5.0, horizon=8.0), TrackingWeights(), 1e-3, 1e-3)
    x0 = model.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0))  # the core's state
    start = np.concatenate([x0[9:18], x0[23:26], x0[20:23], x0[18:20]])  # R_b, omega_b, omega_s, p
    return model, c, x0, plan_trajectory(model, c, start)


def _reference_rate(prm):
    """The vector field of the plan's sample [R_b, omega_b, omega_s, p] under a held torque, from the
    Newton-Euler formulation of tests/reference_models.py (not the C core): R_b' = omega_b^ R_b,
    the accelerations, and p' = r_s (omega_s,y, -omega_s,x) (rolling without slip)."""

    def f(s, tau):
        R_b, w_b, w_s = s[:9].reshape(3, 3), s[9:12], s[12:15]
        a_s, a_b = newton_euler_accelerations(np.eye(3), R_b, w_s, w_b, tau, np.zeros(3), prm)
        return np.concatenate([(skew(w_b) @ R_b).ravel(), a_b, a_s, prm["r_s"] * np.array([w_s[1], -w_s[0]])])

    return f


def test_each_planned_sample_follows_from_the_one_before_by_the_newton_euler_dynamics(circle_plan):
    """The plan obeys the dynamics, it is not a path with torques beside it: from each planned
    sample (every 16th), one classical RK4 step of h of the independent Newton-Euler model
    (tests/reference_models.py) under the planned torque gives the next sample to the
    integrators' difference (O(h^5): 1e-11 here; a torque 0.1 % off moves it by 5e-6 or more)."""
    model, c, _, plan = circle_plan
    f, h = _reference_rate(ref_params(model.params)), c.h
    for k in range(0, plan.tau.shape[0], 16):
        s, u = plan.samples[k], plan.tau[k]
        k1 = f(s, u)
        k2 = f(s + h / 2 * k1, u)
        k3 = f(s + h / 2 * k2, u)
        k4 = f(s + h * k3, u)
        step = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert np.abs(step - plan.samples[k + 1]).max() < 1e-9 * (1 + np.abs(s).max()), k


def test_the_plan_converges_onto_the_circle_within_its_limits(circle_plan):
    """The planner converged, stays within max_tilt and follows the circle after
    the lead-in to well below the 1 mm the tracker is asked for (the end of the horizon relaxes,
    so the check stops 1 s before it)."""
    _, c, _, plan = circle_plan
    assert plan.problems == []
    assert plan.info["max_tilt"] <= math.pi / 4
    after = (plan.t >= 5.0) & (plan.t <= 7.0)
    ref = np.array([CIRCLE.value(t)[0] for t in plan.t[after]])
    assert np.sqrt(np.mean(np.sum((plan.p[after] - ref) ** 2, axis=1))) < 2e-4


def test_the_reference_blends_from_the_start_onto_the_path_with_its_derivative():
    """r(0) = p0 at rest, r(t) = path(t) from the lead-in on, and the velocity it gives is the
    derivative of its position (central differences)."""
    c = traj_struct(CIRCLE, PlanParams(lead_in=2.0), TrackingWeights(), 1e-3, 1e-3)
    p0 = (ctypes.c_double * 2)(0.3, -0.2)

    def r(t):
        out = (ctypes.c_double * 4)()
        lib.bb_traj_reference(ctypes.byref(c), p0, t, out)
        return np.array(out)

    assert np.allclose(r(0.0), [0.3, -0.2, 0.0, 0.0], atol=1e-15)
    for t in (2.0, 3.7):
        p, v, _ = CIRCLE.value(t)
        assert np.allclose(r(t), [*p, *v], atol=1e-12)
    for t in (0.4, 1.1, 1.9):
        eps = 1e-6
        assert np.allclose((r(t + eps)[:2] - r(t - eps)[:2]) / (2 * eps), r(t)[2:], atol=1e-6)


def test_the_figure_eight_is_a_lemniscate_with_its_velocity_and_acceleration():
    """p = c0 + a [sin ct, sin(2ct)/2]; v and a are its derivatives (central differences)."""
    ref = Reference(kind="figure8", radius=2.0, rate=0.8, center=(0.5, -1.0))
    for t in (0.0, 0.7, 3.1):
        p, v, a = (np.array(x) for x in ref.value(t))
        assert np.allclose(p, [0.5 + 2.0 * math.sin(0.8 * t), -1.0 + math.sin(1.6 * t)], atol=1e-15)
        eps = 1e-6
        pp, vp, _ = (np.array(x) for x in ref.value(t + eps))
        pm, vm, _ = (np.array(x) for x in ref.value(t - eps))
        assert np.allclose((pp - pm) / (2 * eps), v, atol=1e-6)
        assert np.allclose((vp - vm) / (2 * eps), a, atol=1e-6)


def _tracker(c, plan, gains=None):
    """``track(k, sample, z) -> outputs`` of bb_traj_track at the plan's sample time k h (``z``, the
    position-error integral, is updated in place), with the plan's gains or ``gains``."""
    y, K = np.zeros(21), np.ascontiguousarray(plan.K if gains is None else gains)

    def track(k, sample, z):
        s = np.ascontiguousarray(sample, dtype=float)
        lib.bb_traj_track(
            ctypes.byref(c), 3, plan.samples.ctypes.data, plan.tau.ctypes.data, K.ctypes.data,
            plan.psi.ctypes.data, k * c.h, s.ctypes.data, z.ctypes.data, y.ctypes.data,
        )  # fmt: skip
        return y.copy()

    return track


def _offset(sample, delta):
    """The sample x-bar (+) delta of docs/trajectory.md: R_b = exp(theta_b^) R-bar_b (a left error),
    the rates and the position added."""
    out = np.array(sample, dtype=float)
    out[:9] = (exp_so3(delta[:3]) @ out[:9].reshape(3, 3)).ravel()
    out[9:] += delta[3:]
    return out


def test_on_the_plan_the_tracker_gives_the_planned_torque_and_off_it_responds_as_minus_k_to_first_order(
    circle_plan,
):
    """At a planned sample the error is zero: u = u_k, the outputs are the planned p and R_b and
    zero errors. Off it, the torque's derivative along each of the 11 directions of the error of
    docs/trajectory.md (theta_b a left error on SO(3), the rates, the position), by central
    differences of the state, is -K_k's column: the gains act on the documented error."""
    _, c, _, plan = circle_plan
    k, track = 5500, _tracker(c, plan)
    out = track(k, plan.samples[k], np.zeros(2))
    assert np.array_equal(out[:3], plan.tau[k])
    assert np.all(out[3:] == np.concatenate([plan.p[k], plan.R_b[k].ravel(), np.zeros(7)]))
    eps = 1e-6
    for i in range(11):
        d = eps * np.eye(11)[i]
        du = track(k, _offset(plan.samples[k], d), np.zeros(2)) - track(k, _offset(plan.samples[k], -d), np.zeros(2))
        np.testing.assert_allclose(du[:3] / (2 * eps), -plan.K[k][:, i], rtol=1e-5, atol=1e-6 * np.abs(plan.K[k]).max())


def _closed_loop(model, c, plan, k0, delta, gains, seconds):
    """Position and attitude error norms of the plant (the core's step) under the tracker with
    ``gains`` from x-bar_k0 (+) delta, one per sample."""
    track = _tracker(c, plan, gains)
    s = _offset(plan.samples[k0], delta)
    x = model.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0))
    z, errors = np.zeros(2), []
    for k in range(k0, k0 + int(round(seconds / c.h))):
        x[9:18], x[23:26], x[20:23], x[18:20] = s[:9], s[9:12], s[12:15], s[15:17]
        out = track(k, s, z)
        errors.append((np.linalg.norm(out[17:19]), np.linalg.norm(out[14:17])))
        assert model.advance(x, out[:3], np.zeros(3), c.h, c.h_int, 100_000) in (0, ST_SATURATED)
        s = np.concatenate([x[9:18], x[23:26], x[20:23], x[18:20]])
    return np.array(errors)


def test_the_tracker_brings_the_plant_back_onto_the_plan_which_without_it_falls(circle_plan):
    """The TVLQR gains stabilise the plan (the property they are for, whatever computed them): from
    2 cm off the circle, tilted by 0.8 deg and spinning at 0.05 rad/s, the plant under the tracker
    is back within a tenth of the position offset and of the tilt after 2.5 s; the plan's torques
    alone (K = 0) let the same offset grow into a fall, and gains of the wrong sign diverge."""
    model, c, _, plan = circle_plan
    delta = np.array([0.01, -0.01, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.02, -0.01])
    e = _closed_loop(model, c, plan, 4500, delta, plan.K, 2.5)
    assert e[-1, 0] < 0.1 * e[0, 0] and e[-1, 1] < 0.1 * e[0, 1], (e[0], e[-1])
    assert np.abs(e).max() < 0.1  # no excursion on the way (m, rad)
    for gains in (np.zeros_like(plan.K), -plan.K):
        e = _closed_loop(model, c, plan, 4500, delta, gains, 2.5)
        assert e[-1, 0] > 10 * e[0, 0], (e[0], e[-1])


def test_the_controller_plans_at_its_first_sample_from_the_state_it_is_given():
    """The library controller's first update plans from the given state and time: the plan's first
    sample is that state, and a sample there gives the planned torque and zero error."""
    ctl = TrajectoryController(CIRCLE, PlanParams(lead_in=1.0, horizon=1.0, max_iter=3), warn=lambda m: None)
    R = np.eye(3)
    tau = ctl.update(2.5, R, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.4, 0.1))
    assert np.array_equal(ctl.plan.samples[0], np.concatenate([R.ravel(), np.zeros(6), [0.4, 0.1]]))
    assert ctl.t0 == 2.5 and np.array_equal(tau, ctl.plan.tau[0]) and not np.any(ctl.y[14:19])


@pytest.mark.parametrize(
    "plan, tracking, h, message",
    [
        (PlanParams(horizon=0.0), TrackingWeights(), 1e-3, "parameter 'horizon' must be > 0"),
        (PlanParams(max_tilt=2.0), TrackingWeights(), 1e-3, "parameter 'max_tilt' must lie in (0, pi/2) rad"),
        (PlanParams(lead_in=-1.0), TrackingWeights(), 1e-3, "parameter 'lead_in' must be >= 0"),
        (PlanParams(jacobian_stride=0), TrackingWeights(), 1e-3, "parameter 'jacobian_stride' must be >= 1"),
        (PlanParams(q_p=-1.0), TrackingWeights(), 1e-3, "parameter 'q_p' must be >= 0"),
        (PlanParams(), TrackingWeights(k_i=math.nan), 1e-3, "parameter 'k_i' must be finite"),
        (PlanParams(), TrackingWeights(k_u=0.0), 1e-3, "parameter 'k_u' must be > 0"),
        (PlanParams(), TrackingWeights(tau_sat=5.0), 1e-3, "parameter 'tau_sat' must be finite and >= max_torque"),
        (PlanParams(max_iter=2.0), TrackingWeights(), 1e-3, "parameter 'max_iter' must be an integer"),
        (PlanParams(), TrackingWeights(), 0.0, "parameter 'sample_period' (the plan's step) must be > 0"),
        (PlanParams(horizon=1e5), TrackingWeights(), 1e-3, "parameter 'horizon' must give 1 to 10000000 samples"),
    ],
)
def test_bad_parameters_are_refused_naming_them(plan, tracking, h, message):
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        TrajectoryController(CIRCLE, plan, tracking, sample_period=h)


def test_the_kernel_struct_and_the_parameter_classes_name_the_same_fields():
    """CTrajParams has the C struct's size, and every PlanParams and TrackingWeights field (but the
    horizon, which becomes n) is one of its fields: a field added on one side only, or renamed,
    cannot silently stay at zero."""
    assert ctypes.sizeof(CTrajParams) == lib.bb_traj_params_size()
    c_fields = {f[0] for f in CTrajParams._fields_}
    py_fields = set(PlanParams.__dataclass_fields__) | set(TrackingWeights.__dataclass_fields__)
    assert py_fields - {"horizon"} <= c_fields


def test_the_controller_refuses_bad_inputs_naming_them_before_it_plans():
    ctl = TrajectoryController(CIRCLE, PlanParams(lead_in=1.0, horizon=1.0, max_iter=3), warn=lambda m: None)
    with pytest.raises(ValueError, match="input 'omega_s' of the controller is not finite"):
        ctl.update(0.0, np.eye(3), (0.0, 0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="input 'R_b' is not a rotation"):
        ctl.update(0.0, 2 * np.eye(3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0))
    assert ctl.plan is None


@pytest.mark.slow
def test_a_plan_replayed_open_loop_on_the_plant_fmu_follows_it_to_1e_6_over_half_a_second(circle_plan, fmu_dir):
    """Must-show 1: the planned torques, fed open loop to the native BallbotPlant FMU (nothing but
    the .fmu) at the plan's own step from the plan's initial state, give the planned R_b, omega_b,
    omega_s and p to 1e-6 over the first 0.5 s (the plant is unstable: the open-loop replay
    departs from the plan after that at the rate of its fall)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    _, c, _, plan = circle_plan
    fmu = fmu_dir / "BallbotPlant.fmu"
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [f"R_b[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]
    names += [f"{s}[{i}]" for s in ("omega_b", "omega_s") for i in (1, 2, 3)] + ["p[1]", "p[2]"]
    out, tau = [vr[n] for n in names], [vr[f"tau[{j}]"] for j in (1, 2, 3)]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier="BallbotPlant", instanceName="p")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    worst = 0.0
    for k in range(int(round(0.5 / c.h))):
        slave.setReal(tau, list(plan.tau[k]))
        slave.doStep(k * c.h, c.h)
        worst = max(worst, float(np.max(np.abs(np.array(slave.getReal(out)) - plan.samples[k + 1]))))
    slave.terminate()
    slave.freeInstance()
    assert worst <= 1e-6, worst


@pytest.mark.slow
def test_the_planned_pipeline_balances_every_draw_the_sliding_mode_balances(tmp_path, fmu_dir):
    """Must-show 4: in mc-uncertainty (200 robots: masses and inertias +-30 %, l +-20 %, friction
    +-50 %), the planned pipeline (station-planned) balances at least as many draws as the thesis'
    sliding mode on S^2 (station-smc-s2), on the same draws: the shipped spec with only those two
    pipelines (the first pipeline's values are the draws' base, so its draws are the shipped ones)."""
    import re
    from pathlib import Path

    from scenarios.studies.sweeping import load_sweep, run_sweep

    shipped = Path(__file__).resolve().parents[1] / "scenarios" / "catalogue" / "sweeps" / "mc-uncertainty.toml"
    text = shipped.read_text()
    two = re.sub(
        r"pipelines = \{[^}]*\}", 'pipelines = { smc-s2-station = "station-smc-s2", planned = "station-planned" }', text
    )
    (tmp_path / "mc-two.toml").write_text(two)
    sweep = load_sweep(tmp_path / "mc-two.toml", fmu_dir)
    assert sweep.samples == load_sweep(shipped, fmu_dir).samples
    rows, _ = run_sweep(sweep, fmu_dir, workers=2)
    balanced = {p: sum(bool(r["success"]) for r in rows if r["pipeline"] == p) for p in sweep.pipelines}
    print(balanced)
    assert balanced["planned"] >= balanced["smc-s2-station"], balanced
    assert not [r for r in rows if r["status"] not in ("ok", "stopped")], "a run failed"
