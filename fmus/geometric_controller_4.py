"""Controller FMU: the geometric controller for the four-wheel robot (``BallbotPlant4``)."""

from fmus._geometric_controller import GeometricControllerAdapter
from fmus._slave import Slave


class GeometricController4(GeometricControllerAdapter, Slave):
    """Sampled geometric controller with four torque outputs: the least-norm wheel torques of the
    same body torque over four omni-wheels 90 degrees apart."""

    description = "Geometric attitude control with position planner for the four-wheel ballbot (BallbotPlant4)"
    n_wheels = 4

    def __init__(self, **kwargs):
        # defined in this script: pythonfmu 0.7 re-runs the script at every instantiation, and a
        # script with no function of its own has its module dict freed under it (a segfault at the
        # second instantiation, test_fmu_state.test_100_instantiate_free_cycles)
        super().__init__(**kwargs)
