"""The trajectory planner and its tracker (controller/trajectory.py, docs/trajectory.md): the plan
is a solution of the plant's own step, the reference blend and the figure-eight are what their
formulas say, the tracker is the TVLQR law it claims to be, and bad parameters are refused."""

import ctypes
import math

import numpy as np
import pytest

from controller._core import CTrajParams, lib
from controller.reference import Reference
from controller.trajectory import PlanParams, TrackingWeights, TrajectoryController, plan_trajectory, traj_struct
from plant import BallbotModel, BallbotParams

CIRCLE = Reference(kind="circle", radius=2.0, rate=2 * math.pi / 5)  # (5-78), as scenarios/catalogue/circle.toml


@pytest.fixture(scope="module")
def circle_plan():
    """An 8 s plan onto the circle from upright at rest at the origin (5 s lead-in)."""
    model = BallbotModel(BallbotParams())
    c = traj_struct(CIRCLE, PlanParams(lead_in=5.0, horizon=8.0), TrackingWeights(), 1e-3, 1e-3)
    x0 = model.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0))  # the core's state
    start = np.concatenate([x0[9:18], x0[23:26], x0[20:23], x0[18:20]])  # R_b, omega_b, omega_s, p
    return model, c, x0, plan_trajectory(model, c, start)


def test_the_plan_is_a_rollout_of_the_model_cores_step_bit_for_bit(circle_plan):
    """Replaying the planned torques through bb_advance from x0 gives every planned sample
    exactly: the plan obeys the dynamics, it is not a path with torques beside it."""
    model, c, x0, plan = circle_plan
    x = x0.copy()
    for k in range(plan.tau.shape[0]):
        assert model.advance(x, plan.tau[k], np.zeros(3), c.h, c.h_int, 100_000) == 0
        got = np.concatenate([x[9:18], x[23:26], x[20:23], x[18:20]])
        assert np.array_equal(got, plan.samples[k + 1]), k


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


def test_on_the_plan_the_tracker_gives_the_planned_torque_and_its_gains_act_on_the_error(circle_plan):
    """At a planned sample the error is zero and u = u_k; off the plan, u - u_k = -K_k [delta; z]
    with delta the Lie-algebra error (a small position offset changes only the position columns),
    and z grows by h Rot(psi_k)^T (p - p_k)."""
    _, c, _, plan = circle_plan
    k = 5500
    y, z = np.zeros(21), np.zeros(2)

    def track(sample, z):
        s = np.ascontiguousarray(sample)
        lib.bb_traj_track(
            ctypes.byref(c), 3, plan.samples.ctypes.data, plan.tau.ctypes.data, plan.K.ctypes.data,
            plan.psi.ctypes.data, k * c.h, s.ctypes.data, z.ctypes.data, y.ctypes.data,
        )  # fmt: skip
        return y.copy()

    out = track(plan.samples[k], z)
    assert np.array_equal(out[:3], plan.tau[k]) and np.all(
        out[3:] == np.concatenate([plan.p[k], plan.R_b[k].ravel(), np.zeros(7)])
    )
    dp = np.array([1e-3, -2e-3])
    off = plan.samples[k].copy()
    off[15:17] += dp
    z = np.zeros(2)
    out = track(off, z)
    assert np.allclose(out[:3], plan.tau[k] - plan.K[k][:, 9:11] @ dp, atol=1e-15)
    ps = plan.psi[k]
    rot = np.array([[math.cos(ps), -math.sin(ps)], [math.sin(ps), math.cos(ps)]])
    assert np.allclose(z, c.h * rot.T @ dp, atol=1e-18)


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

    shipped = Path(__file__).resolve().parents[1] / "scenarios" / "sweeps" / "mc-uncertainty.toml"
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
