"""Shared fixtures: the thesis' initial states and the FMUs built once per test session."""

import dataclasses
import math
from pathlib import Path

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
def fmu_dir(request, tmp_path_factory):
    """All FMUs of the project, built once into a session folder: with the binaries of every
    platform when the session holds a slow test (other hosts, wine, the binaries' formats), else
    for this host alone (the fast tier: no cross-compiling)."""
    from fmus.build import build_all

    d = tmp_path_factory.mktemp("fmus")
    build_all(d, host_only=not any(item.get_closest_marker("slow") for item in request.session.items))
    return d


@pytest.fixture(scope="session")
def test_fmu_dir(fmu_dir):
    """The project's FMUs plus the test-only SampledGain FMU, in one folder."""
    from pathlib import Path

    from fmus.build import build_fmu

    build_fmu(Path(__file__).parent / "fmus" / "sampled_gain.py", ("fmus",), fmu_dir)
    return fmu_dir


@pytest.fixture(scope="session")
def gate_fmu_dir(fmu_dir):
    """The project's FMUs plus the test-only Gate FMU (tests/fmus/gate.py: holds a chosen run at
    its first step until released), in one folder."""
    from pathlib import Path

    from fmus.build import build_fmu

    build_fmu(Path(__file__).parent / "fmus" / "gate.py", ("fmus",), fmu_dir)
    return fmu_dir


def gated_scenario(folder, name="station-smc-s2"):
    """A copy of the shipped scenario ``name`` in ``folder`` with a Gate component (unconnected:
    the runs are those of ``name``); returns the copy's path without ".toml", which a sweep's
    pipelines or a tune spec's scenario take as its name."""
    from scenarios.api import scenario_path

    path = Path(folder) / f"{name}-gated.toml"
    path.write_text(scenario_path(name).read_text() + '\n[components.gate]\nfmu = "Gate"\n')
    return str(path.with_suffix(""))


def release_gate(folder):
    """Release every run a Gate holds in ``folder`` now (a line and an end of file on its FIFO);
    False if none is waiting."""
    import errno
    import os

    try:
        fd = os.open(Path(folder) / "release", os.O_WRONLY | os.O_NONBLOCK)
    except OSError as e:
        if e.errno in (errno.ENXIO, errno.ENOENT):  # no reader yet, or no FIFO
            return False
        raise
    try:
        os.write(fd, b"go\n")
    finally:
        os.close(fd)
    return True


def write_scenario(tmp_path, text, name="case"):
    """Write a scenario file and return its path."""
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def pytest_collection_modifyitems(items):
    """A test that runs whole shipped scenarios (through ``scenario_result``) is in the full tier
    (``slow``), wherever it is written."""
    for item in items:
        if "scenario_result" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def scenario_result(fmu_dir):
    """Run a shipped scenario once per session and ``--set``-style overrides:
    ``scenario_result("push")``, ``scenario_result("push", {"ctrl.delay": 1})`` -> RunResult."""
    import json

    from scenarios.outputs.doctables import fresh_run

    cache = {}

    def get(name, overrides=None):
        key = (name, json.dumps(overrides or {}, sort_keys=True))
        if key not in cache:
            result = fresh_run(fmu_dir, name, overrides or {})
            for a in (result.t, *result.data.values()):  # shared by every test: read-only
                a.setflags(write=False)
            cache[key] = result
        return cache[key]

    return get


@pytest.fixture(scope="session")
def table_runner(scenario_result):
    """A ``runner`` for scenarios.outputs.doctables.render: the session's run of each row (a fresh run the
    first time any test asks for that scenario and those overrides)."""
    return lambda fmu_dir, scenario, overrides: scenario_result(scenario, overrides)


def expect_error(f, call, *args, says):
    """``call(*args)`` returns fmi2Error (an FMICallException with status 3) and the FMU instance
    ``f`` (scenarios.engine.fmu.FmuInstance) logs a message containing ``says``."""
    from fmpy.fmi1 import FMICallException

    n = len(f.log)
    with pytest.raises(FMICallException) as err:
        call(*args)
    assert err.value.status == 3, err.value
    text = " | ".join(m for _, m in f.log[n:])
    assert says in text, text


def cli_args(fmus, out, *args):
    """The command line ``python -m scenarios.command.cli --fmus FMUS --out OUT ARGS...`` (as a list)."""
    import sys

    return [sys.executable, "-m", "scenarios.command.cli", "--fmus", str(fmus), "--out", str(out), *args]
