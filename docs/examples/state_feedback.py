"""A controller FMU of your own: state feedback u = -K x around upright, written with nothing but
pythonfmu (no ballbot-fmi code), as a user would for another tool.

Build it with pythonfmu's own command (outside the project's build list)::

    pythonfmu build -f docs/examples/state_feedback.py -d my_fmus

and name the file in a scenario: ``fmu = "my_fmus/StateFeedback.fmu"`` (docs/own-components.md).

The state is the linear pipeline's (thesis 7-2-2):
x = [v_x, v_y, omega_b (3), p_x, p_y, theta (3)], theta the R_z R_y R_x angles of R_b
(atan2 forms), and tau = -K x with the 3 x 10 gain K given as parameters ``K[i,j]``.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class StateFeedback(Fmi2Slave):
    """tau = -K x from the plant's state outputs, computed at each communication point."""

    author = "a ballbot-fmi user"
    description = "State feedback tau = -K x about upright (x: v, omega_b, p, Euler angles of R_b)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values = {}
        inputs = (
            [f"R_b[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]
            + [f"omega_b[{i}]" for i in (1, 2, 3)]
            + [f"p[{i}]" for i in (1, 2)]
            + [f"v[{i}]" for i in (1, 2)]
        )
        for name in inputs:
            self._declare(name, Fmi2Causality.input, 1.0 if name in ("R_b[1,1]", "R_b[2,2]", "R_b[3,3]") else 0.0)
        for i in (1, 2, 3):
            for j in range(1, 11):
                self._declare(f"K[{i},{j}]", Fmi2Causality.parameter, 0.0, Fmi2Variability.fixed)
        for i in (1, 2, 3):
            self._declare(f"tau[{i}]", Fmi2Causality.output, 0.0)

    def _declare(self, name, causality, start, variability=Fmi2Variability.continuous):
        self.values[name] = start
        settable = causality in (Fmi2Causality.input, Fmi2Causality.parameter)
        initial = Fmi2Initial.exact if causality == Fmi2Causality.output else None  # held from the start value
        self.register_variable(
            Real(
                name,
                causality=causality,
                variability=variability,
                start=start,
                initial=initial,
                getter=lambda: self.values[name],
                setter=(lambda v: self.values.__setitem__(name, v)) if settable else None,
            )
        )

    def do_step(self, current_time, step_size):
        v = self.values
        R = [[v[f"R_b[{i},{j}]"] for j in (1, 2, 3)] for i in (1, 2, 3)]
        theta = [
            math.atan2(R[2][1], R[2][2]),
            math.atan2(-R[2][0], math.hypot(R[2][1], R[2][2])),
            math.atan2(R[1][0], R[0][0]),
        ]
        x = [v["v[1]"], v["v[2]"], v["omega_b[1]"], v["omega_b[2]"], v["omega_b[3]"], v["p[1]"], v["p[2]"], *theta]
        for i in (1, 2, 3):
            v[f"tau[{i}]"] = -sum(v[f"K[{i},{j}]"] * x[j - 1] for j in range(1, 11))
        return True
