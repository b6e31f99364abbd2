"""The native FMUs: for each, its variables (from the library's parameter classes and signal
layouts, in the value-reference order of the earlier pythonfmu FMUs, less their ``fmu_time``), its
model part (``fmus/native/<part>.c``) and the C kernels it is built from.

Each FMU's names, units, causality, start values and vendor annotation are those of the library
object it stands for, so that scenarios and the master see no difference (docs/other-tools.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from controller.geometric import AttitudeGains, PlannerParams, controller_outputs
from controller.reference import MAX_VERTICES, REFERENCE, Reference
from controller.ripple import RippleParams, ripple_outputs
from controller.trajectory import TRAJECTORY_OUTPUTS, PlanParams, TrackingWeights
from observer.geometric import OBSERVER_DIAGNOSTICS, ObserverGains
from plant import BallbotParams, InitialState, SensorParams, omni_wheel_layout
from plant.disturbance import DisturbanceSchedule
from plant.params import ACTUATOR_FIELDS
from plant.system import (
    CONTROLLER_STATE,
    DEFAULT_H_INT,
    INPUTS,
    STATE_SIGNALS,
    plant_inputs,
    plant_outputs,
    sensor_layout,
)

from ..variables import Var, dataclass_vars, number_offsets, signal_vars

__all__ = ["Model", "MODELS", "PLANT_CLASSES"]

#: the plant FMUs' parameter classes (checked at scenario load, scenarios/engine/fmu.py)
PLANT_CLASSES = (BallbotParams, SensorParams, InitialState)
#: what fmus/native/ballbot_params.h looks up beyond the model parameters every such FMU declares
MODEL_OPTIONAL = (*ACTUATOR_FIELDS, "alpha")
#: thesis equations each model part implements (documentation/index.html)
PLANT_EQUATIONS = [
    ("reduced equations of motion, mass-matrix blocks M11, M12, M21, M22, bias h = C q̇", "(4-55)"),
    (
        "friction D of sphere-body and sphere-floor (Coulomb with a saturation of width coulomb_width, viscous)",
        "(4-52)–(4-54)",
    ),
    ("input map B = (r_s/r_w)[I; −I] R_b W, wheel matrix W = [r̂_j × û_j]", "(4-43), (4-48)"),
    ("partition ω̇_s = f1 + g1 τ, ω̇_b = f2 + g2 τ", "(5-6)"),
    ("static relation f(b3) = −(M11 + M21)⁻¹ G", "(5-70)"),
    ("3D pendulum about the held ball centre (Pendulum3D)", "(6-31), (6-32)"),
    ("gyroscope, accelerometer, magnetometer, encoders", "(6-3), (6-5), (6-6), section 6-1"),
    ("Runge–Kutta–Munthe-Kaas order 4 on SO(3) × SO(3) × R², exact dexp⁻¹", "chapter 3 (Lie-group integration)"),
]


@dataclass
class Model:
    """One native FMU: its variables and where its C comes from.

    ``part``: the model part's name (``<part>.c`` and ``<part>.h`` in fmus/native);
    ``kernels``: csrc folders beside the model core (plant/csrc) whose files it needs;
    ``defines``: further macros of its config.h; ``optional``: names the model part looks up
    that this FMU may not declare (their ``V_`` macro is -1); ``timing``: outputs ``sampled``
    (doStep(t, h) publishes the sample at t) or ``continuous`` (the state at t + h);
    ``variable_step``: canHandleVariableCommunicationStepSize (False: one step, a parameter)."""

    name: str
    description: str
    variables: list
    part: str
    classes: tuple
    equations: list
    timing: str = "sampled"
    kernels: tuple = ()
    defines: dict = field(default_factory=dict)
    optional: tuple = ()
    warnings: str = ""
    variable_step: bool = True

    def __post_init__(self):
        fmu_error = Var(
            "fmu_error",
            "Boolean",
            "local",
            None,
            "true once the FMU has reported an error (the reason is in its log)",
            False,
        )
        self.variables = number_offsets([fmu_error, *self.variables])


# --- plants -----------------------------------------------------------------------------------
def plant_variables(pendulum, n_wheels=3) -> list[Var]:
    """The variables of BallbotPlant (``pendulum`` False; ``n_wheels`` omni-wheels) or Pendulum3D."""
    out = dataclass_vars(BallbotParams().for_wheels(n_wheels), (*ACTUATOR_FIELDS, "alpha") if pendulum else ())
    out += dataclass_vars(SensorParams().for_wheels(n_wheels))
    out += dataclass_vars(InitialState(), ("omega_s0", "p0") if pendulum else ())
    out.append(Var("h_int", "Real", "parameter", "s", "maximum internal integration step (RKMK4)", DEFAULT_H_INT))
    if not pendulum:
        out.append(
            Var(
                "wheel_layout",
                "String",
                "parameter",
                None,
                f"omni{n_wheels}: {n_wheels} omni-wheels evenly spaced at alpha; custom: the vectors r_hat, u_hat",
                f"omni{n_wheels}",
            )
        )
        for name, vectors, doc in zip(
            ("r_hat", "u_hat"),
            omni_wheel_layout(BallbotParams().alpha, n_wheels),
            ("ball centre to contact point", "force direction on the ball"),
            strict=True,
        ):
            out += [
                Var(
                    f"{name}[{j + 1},{i + 1}]",
                    "Real",
                    "parameter",
                    "1",
                    f"custom layout: wheel {j + 1} unit vector, {doc} (body frame), component {i + 1}",
                    float(vectors[j][i]),
                )
                for j in range(n_wheels)
                for i in range(3)
            ]
    inputs, outputs = plant_inputs(n_wheels).scalars(), plant_outputs(n_wheels).scalars()
    out += [Var(n, "Real", "input", u, d, 0.0) for n, u, d in inputs if not pendulum or n.startswith("tau_dist")]
    keep = ("R_b", "omega_b", "b3", "gyro", "acc", "mag", "energy")
    out += [Var(n, "Real", "output", u, d, 0.0) for n, u, d in outputs if not pendulum or n.split("[")[0] in keep]
    if not pendulum:
        out.append(Var("fallen", "Boolean", "output", None, "body below horizontal (b3z < 0)", False))
    return out


def _plant(name, description, pendulum, n_wheels=3):
    return Model(
        name,
        description,
        plant_variables(pendulum, n_wheels),
        "plant_fmu",
        PLANT_CLASSES,
        PLANT_EQUATIONS,
        timing="continuous",
        defines={
            "FIXED_BALL": int(pendulum),
            "N_WHEELS": n_wheels,
            "OMNI_LAYOUT": f'"omni{n_wheels}"',
        },
        optional=(
            *ACTUATOR_FIELDS,
            "alpha",
            "p0",
            "omega_s0",
            "wheel_layout",
            "r_hat",
            "u_hat",
            "tau",
            "fallen",
        ),
        warnings="torque saturation, body below horizontal",
    )


# --- controller, observers, sources -----------------------------------------------------------
def controller_variables(n_wheels) -> list[Var]:
    """GeometricController (three wheels) or GeometricController4: gains, planner, the controller's
    own model, the state and reference in, torques and diagnostics out."""
    return [
        *dataclass_vars(AttitudeGains()),
        *dataclass_vars(PlannerParams()),
        *dataclass_vars(BallbotParams(), ACTUATOR_FIELDS),
        Var("use_friction", "Boolean", "parameter", None, "include the model's friction in f2 (known friction)", False),
        Var(
            "omega_s_dot_max",
            "Real",
            "calculatedParameter",
            "rad/s2",
            "maximum sphere acceleration |f(b3_max)| at max_tilt (5-76)",
            0.0,
        ),
        *signal_vars(CONTROLLER_STATE, "input"),
        *signal_vars(REFERENCE, "input"),
        *signal_vars(controller_outputs(n_wheels), "output"),
        Var("saturated", "Boolean", "output", None, "torque clipped at tau_sat this sample", False),
        Var("out_of_domain", "Boolean", "output", None, "b3z <= 0 or g2 singular this sample (Lemma 1)", False),
    ]


def observer_variables() -> list[Var]:
    """GeometricObserver: gains, the observer's own model, sensors and torques in, the standard
    state estimate and diagnostics out."""
    return [
        *dataclass_vars(ObserverGains()),
        *dataclass_vars(BallbotParams(), ACTUATOR_FIELDS),
        Var("use_friction", "Boolean", "parameter", None, "keep the model's friction in the prediction", False),
        Var("h_int", "Real", "parameter", "s", "internal step of the prediction", DEFAULT_H_INT),
        *signal_vars(sensor_layout(), "input"),
        *signal_vars(INPUTS, "input"),
        *signal_vars(STATE_SIGNALS, "output"),
        *signal_vars(OBSERVER_DIAGNOSTICS, "output"),
        Var(
            "attitude_fallback",
            "Boolean",
            "output",
            None,
            "acc/mag unusable this sample: last good attitude kept",
            False,
        ),
    ]


def reference_variables() -> list[Var]:
    """ReferenceGenerator: the reference's parameters, its vertex table, p_ref, v_ref, a_ref out."""
    return [*reference_parameters(), *signal_vars(REFERENCE, "output")]


def reference_parameters() -> list[Var]:
    """The reference's parameters and its vertex table (the ReferenceGenerator's, the
    TrajectoryController's path)."""
    default = Reference()
    vertices = [
        Var(f"vertices[{i + 1},{j + 1}]", "Real", "parameter", "m", f"vertex {i + 1}, {'xy'[j]}", xy[j])
        for i in range(MAX_VERTICES)
        for xy in [default.vertices[i] if i < len(default.vertices) else (0.0, 0.0)]
        for j in range(2)
    ]
    return [
        *dataclass_vars(default, ("vertices",)),
        Var(
            "n_vertices",
            "Integer",
            "parameter",
            None,
            f"number of vertices used (2..{MAX_VERTICES})",
            len(default.vertices),
        ),
        *vertices,
    ]


def trajectory_variables() -> list[Var]:
    """TrajectoryController: the path, the planner's and the tracker's parameters, the controller's
    own model, the state in, the torques, the planned sample and the errors out."""
    return [
        *reference_parameters(),
        *dataclass_vars(PlanParams()),
        *dataclass_vars(TrackingWeights()),
        *dataclass_vars(BallbotParams(), ACTUATOR_FIELDS),
        Var("use_friction", "Boolean", "parameter", None, "plan with the model's friction (known friction)", False),
        Var(
            "sample_period",
            "Real",
            "parameter",
            "s",
            "the plan's sample period, which the communication step must be; 0: the first communication step",
            0.0,
        ),
        Var(
            "h_int",
            "Real",
            "parameter",
            "s",
            "integrator step of the plan inside a sample (the plant's)",
            DEFAULT_H_INT,
        ),
        *signal_vars(CONTROLLER_STATE, "input"),
        *signal_vars(TRAJECTORY_OUTPUTS, "output"),
    ]


def ripple_variables(n_wheels) -> list[Var]:
    """RippleCanceller (three wheels) or RippleCanceller4: the canceller's parameters and its own
    model, the commanded torque (``cmd.tau``), the encoders, the gyro and the observer's attitude
    and body rate (``est.R_b``, ``est.omega_b``) in, the torque for the plant and the estimates
    out (inputs in one block, the order of the kernel's arguments)."""
    tau = plant_inputs(n_wheels).select("tau")
    return [
        *dataclass_vars(RippleParams()),
        *dataclass_vars(BallbotParams(), ACTUATOR_FIELDS),
        Var("use_friction", "Boolean", "parameter", None, "keep the model's friction (known friction)", False),
        *signal_vars(tau, "input", "cmd."),
        *signal_vars(sensor_layout(n_wheels).select("enc", "gyro"), "input"),
        *signal_vars(CONTROLLER_STATE.select("R_b", "omega_b"), "input", "est."),
        *signal_vars(tau, "output"),
        *signal_vars(ripple_outputs(n_wheels), "output"),
    ]


def _for_wheels(base, n_wheels):
    """The model name of FMU ``base`` for ``n_wheels`` wheels (``base4`` for four) and what its
    description adds."""
    if n_wheels == 3:
        return base, ""
    return f"{base}{n_wheels}", f" for the {n_wheels}-wheel ballbot (BallbotPlant{n_wheels})"


def _ripple(n_wheels):
    name, what = _for_wheels("RippleCanceller", n_wheels)
    return Model(
        name,
        f"Omni-wheel ripple canceller{what}: estimates each wheel's ripple A sin(n phi + psi) from the encoders "
        "and subtracts it from the commanded torque, between any controller and the plant (docs/ripple.md); "
        "native C, no Python",
        ripple_variables(n_wheels),
        "ripple_fmu",
        (RippleParams, BallbotParams),
        [
            ("the wheel accelerations of the model, the derivative of the encoder rates", "(4-55), errata to (6-9)"),
            ("Kalman filter of the ripple's Fourier coefficients on the measured wheel angles", "docs/ripple.md"),
        ],
        kernels=("controller/csrc",),
        defines={"N_WHEELS": n_wheels},
        optional=MODEL_OPTIONAL,
    )


CONTROLLER_EQUATIONS = [
    ("error functions on SO(3) and S², their rates", "(3-34)–(3-36), (5-2), (5-5)"),
    ("computed torque on SO(3) and S²", "(5-11), (5-12), (5-19)"),
    ("sliding mode on SO(3) and S², sgn or sat switching", "(5-32), (5-44), (5-46), (5-56), (5-58)"),
    ("Lyapunov values", "(5-16), (5-23), (5-45), (5-57)"),
    ("shape-space planner, acceleration limit and inversion of the static relation", "(5-63), (5-67), (5-70)–(5-77)"),
    ("least-norm allocation over more than three wheels", "g2 τ = u − f2"),
]


def _controller(n_wheels):
    name, what = _for_wheels("GeometricController", n_wheels)
    return Model(
        name,
        f"Geometric attitude control (computed torque / sliding mode, SO(3) / S2) with position planner{what}; "
        "native C, no Python",
        controller_variables(n_wheels),
        "controller_fmu",
        (AttitudeGains, PlannerParams, BallbotParams),
        CONTROLLER_EQUATIONS,
        kernels=("controller/csrc",),
        defines={"N_WHEELS": n_wheels},
        optional=MODEL_OPTIONAL,
        warnings="torque clipped at tau_sat, outside the domain of Lemma 1, an input R_b that is no rotation",
    )


MODELS = {
    "BallbotPlant": _plant(
        "BallbotPlant",
        "Coordinate-free 3D ballbot plant (thesis ch. 4) with gyroscope, "
        "accelerometer, magnetometer and encoders (sec. 6-1); native C, no Python",
        False,
    ),
    "BallbotPlant4": _plant(
        "BallbotPlant4",
        "The ballbot plant of BallbotPlant on four omni-wheels (90 degrees apart at alpha): tau and enc "
        "have four entries; native C, no Python",
        False,
        4,
    ),
    "Pendulum3D": _plant(
        "Pendulum3D",
        "3D pendulum (thesis 6-31/6-32): the ballbot body about a fixed pivot, with its sensors; native C, no Python",
        True,
    ),
    "GeometricController": _controller(3),
    "GeometricController4": _controller(4),
    "GeometricObserver": Model(
        "GeometricObserver",
        "Geometric observers of thesis chapter 6: SO(3) (6-25) and the ballbot observer; native C, no Python",
        observer_variables(),
        "observer_fmu",
        (ObserverGains, BallbotParams),
        [
            ("attitude from accelerometer and magnetometer (TRIAD, calibrated)", "(6-12)–(6-17), errata"),
            ("SO(3) observer", "(6-25)"),
            ("ballbot observer, derived or printed form", "(6-50), docs/observer.md"),
            ("prediction: the model core's RKMK4 with the observer's parameter set", "chapter 4"),
        ],
        kernels=("observer/csrc",),
        optional=MODEL_OPTIONAL,
        warnings="accelerometer and magnetometer unusable: last good attitude kept",
    ),
    "PerfectObserver": Model(
        "PerfectObserver",
        "Perfect-state observer: passes the plant's true state on under the standard names; native C, no Python",
        [*signal_vars(STATE_SIGNALS, "input", "true."), *signal_vars(STATE_SIGNALS, "output")],
        "perfect_observer_fmu",
        (),
        defines={"N_SIGNALS": STATE_SIGNALS.size},
        equations=[("the sampled true state under the standard state names", "chapter 5 (perfect-state feedback)")],
    ),
    "ReferenceGenerator": Model(
        "ReferenceGenerator",
        "Position reference for the ballbot: set point, circle (5-78) or segments (5-5-6); native C, no Python",
        reference_variables(),
        "reference_fmu",
        (Reference,),
        [("set point; circle", "(5-78)"), ("sinusoidal segments through the vertices", "section 5-5-6, errata")],
        kernels=("controller/csrc",),
    ),
    "TrajectoryController": Model(
        "TrajectoryController",
        "Exact trajectory tracking: a plan with the full dynamics (iLQR over the model core's step) made at the "
        "first step from the robot's state, tracked by one time-varying LQR for position and attitude with a "
        "path-frame integral (docs/trajectory.md); native C, no Python",
        trajectory_variables(),
        "trajectory_fmu",
        (Reference, PlanParams, TrackingWeights, BallbotParams),
        [
            (
                "the path: set point, circle (5-78), segments (5-5-6), figure-eight, blended from the start",
                "docs/trajectory.md",
            ),
            (
                "iLQR on the Lie-algebra error over the model core's RKMK4 step (thesis 8-1, recommendation 2)",
                "chapter 4",
            ),
            ("TVLQR for position and attitude with a path-frame integral (recommendation 3)", "docs/trajectory.md"),
        ],
        kernels=("controller/csrc",),
        optional=MODEL_OPTIONAL,
        warnings="a plan beyond max_tilt or not converged, the plan's horizon passed, a torque clipped at tau_sat",
        variable_step=False,
    ),
    "RippleCanceller": _ripple(3),
    "RippleCanceller4": _ripple(4),
    "DisturbanceSchedule": Model(
        "DisturbanceSchedule",
        "Disturbance torque schedule (step, pulse, white noise) on the ballbot body, thesis 5-5-5; native C, no Python",
        [*dataclass_vars(DisturbanceSchedule()), *signal_vars(INPUTS.select("tau_dist"), "output")],
        "disturbance_fmu",
        (DisturbanceSchedule,),
        [("step and pulse (the push of 5-5-5); white noise held per period, seeded", "section 5-5-5")],
    ),
}
#: the physical bounds written as min/max of the plants' and models' parameters (the C core
#: enforces the strict ones: > 0)
BOUNDS = {
    **{
        n: (0.0, None)
        for n in (
            "m_s",
            "m_b",
            "j_s",
            "j_b",
            "l",
            "r_s",
            "r_w",
            "g",
            "D_c1",
            "D_v1",
            "D_c2",
            "D_v2",
            "coulomb_width",
            "tau_max",
            "ripple_amplitude",
            "ripple_amplitude2",
            "ripple_switches",
            "gyro_noise",
            "acc_noise",
            "mag_noise",
            "enc_noise",
            "enc_quantum",
            "h_int",
        )
    },
    "alpha": (0.0, math.pi / 2),
}
