"""Shared fixtures: the thesis' initial states and the FMUs built once per test session."""

import dataclasses
import math

import numpy as np
import pytest

from plant import BallbotParams, InitialState

#: section 5-5-1: theta = (30, 40, 110) deg, omega_b(0) = (0.2, 0.1, 0.05) rad/s
THESIS_551 = InitialState(theta0=tuple(math.radians(a) for a in (30.0, 40.0, 110.0)), omega_b0=(0.2, 0.1, 0.05))
#: hanging below the ball (about 170 deg from upright), swinging, ball rolling
HANGING = InitialState(theta0=(math.radians(170.0), 0.3, 0.2), omega_b0=(0.2, 0.1, 0.05), omega_s0=(0.3, -0.2, 0.1))


def ref_params(p: BallbotParams):
    """The parameter dict of tests/reference_models.py for a BallbotParams."""
    d = dataclasses.asdict(p)
    return {k: d[k] for k in ("m_s", "m_b", "j_s", "j_b", "l", "r_s", "r_w", "g", "alpha")}


def random_rotation(rng):
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """All FMUs of the project, built once into a session folder."""
    from fmus.build import build_all

    d = tmp_path_factory.mktemp("fmus")
    build_all(d)
    return d


@pytest.fixture(scope="session")
def test_fmu_dir(fmu_dir):
    """The project's FMUs plus the test-only SampledGain FMU, in one folder."""
    from pathlib import Path

    from fmus.build import build_fmu

    build_fmu(Path(__file__).parent / "fmus" / "sampled_gain.py", ("fmus",), fmu_dir)
    return fmu_dir


def write_scenario(tmp_path, text, name="case"):
    """Write a scenario file and return its path."""
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="session")
def scenario_result(fmu_dir):
    """Run a shipped scenario once per session: ``scenario_result("push")`` -> RunResult."""
    from scenarios.master import run
    from scenarios.scenario import SCENARIO_DIR, load_scenario

    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run(load_scenario(SCENARIO_DIR / f"{name}.toml", fmu_dir))
        return cache[name]

    return get


def expect_error(f, call, *args, says):
    """``call(*args)`` returns fmi2Error (an FMICallException with status 3) and the FMU instance
    ``f`` (scenarios.fmu.FmuInstance) logs a message containing ``says``."""
    from fmpy.fmi1 import FMICallException

    n = len(f.log)
    with pytest.raises(FMICallException) as err:
        call(*args)
    assert err.value.status == 3, err.value
    text = " | ".join(m for _, m in f.log[n:])
    assert says in text, text


def cli_args(fmus, out, *args):
    """The command line ``python -m scenarios.cli --fmus FMUS --out OUT ARGS...`` (as a list)."""
    import sys

    return [sys.executable, "-m", "scenarios.cli", "--fmus", str(fmus), "--out", str(out), *args]
