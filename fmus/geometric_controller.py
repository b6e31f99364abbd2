"""Controller FMU: geometric computed-torque / sliding-mode attitude control on SO(3) or S^2 with
the shape-space position planner, for the three-wheel robot (fmus/_geometric_controller.py)."""

from fmus._geometric_controller import GeometricControllerAdapter
from fmus._slave import Slave


class GeometricController(GeometricControllerAdapter, Slave):
    """Sampled geometric controller (thesis ch. 5) with three torque outputs."""

    description = "Geometric attitude control (computed torque / sliding mode, SO(3) / S2) with position planner"
    n_wheels = 3

    def __init__(self, **kwargs):
        # defined in this script: pythonfmu 0.7 re-runs the script at every instantiation, and a
        # script with no function of its own has its module dict freed under it (a segfault at the
        # second instantiation, test_fmu_state.test_100_instantiate_free_cycles)
        super().__init__(**kwargs)
