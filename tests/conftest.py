"""Shared fixtures: the thesis' initial states and the FMUs built once per test session."""

import contextlib
import dataclasses
import fcntl
import math
import os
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


def shared_dir(tmp_path_factory):
    """A folder every worker of this test session sees (pytest-xdist's workers share the parent of
    their base temporary folders; without xdist, the session's own)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextlib.contextmanager
def exclusive(path):
    """Hold the lock file ``path`` (one holder at a time across the session's processes)."""
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def fmu_dir(request, tmp_path_factory):
    """All FMUs of the project, built once per test session (the first worker to ask builds them,
    the others wait for it): with the binaries of every platform when the session holds a slow
    test (other hosts, wine, the binaries' formats), else for this host alone (the fast tier: no
    cross-compiling). Every worker collects the same tests, so all ask for the same build."""
    from fmus.build import build_all

    root = shared_dir(tmp_path_factory)
    d = root / "fmus"
    with exclusive(root / "fmus.lock"):
        if not (root / "fmus.built").exists():
            build_all(d, host_only=not any(item.get_closest_marker("slow") for item in request.session.items))
            (root / "fmus.built").touch()
    return d


def _with_test_fmu(fmu_dir, tmp_path_factory, script, model):
    """A folder of the project's FMUs (links to ``fmu_dir``'s) and the test-only FMU
    ``tests/fmus/SCRIPT`` (model name ``model``), made once per session by the first worker to ask;
    ``fmu_dir`` itself keeps the project's FMUs alone."""
    from fmus.build import build_fmu

    root = shared_dir(tmp_path_factory)
    d = root / f"fmus-{model}"
    with exclusive(root / "fmus.lock"):
        if not (d / f"{model}.fmu").exists():
            d.mkdir(exist_ok=True)
            for f in [*fmu_dir.glob("*.fmu"), fmu_dir / "fmi3"]:
                if not (d / f.name).is_symlink():  # a failed build's retry finds them there
                    (d / f.name).symlink_to(f)
            build_fmu(Path(__file__).parent / "fmus" / script, ("fmus",), d)
    return d


@pytest.fixture(scope="session")
def test_fmu_dir(fmu_dir, tmp_path_factory):
    """The project's FMUs and the test-only SampledGain FMU, in one folder."""
    return _with_test_fmu(fmu_dir, tmp_path_factory, "sampled_gain.py", "SampledGain")


@pytest.fixture(scope="session")
def gate_fmu_dir(fmu_dir, tmp_path_factory):
    """The project's FMUs and the test-only Gate FMU (tests/fmus/gate.py: holds a chosen run at its
    first step until released), in one folder."""
    return _with_test_fmu(fmu_dir, tmp_path_factory, "gate.py", "Gate")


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
def scenario_result(fmu_dir, tmp_path_factory):
    """Run a shipped scenario once per session and ``--set``-style overrides:
    ``scenario_result("push")``, ``scenario_result("push", {"ctrl.delay": 1})`` -> RunResult.
    Once per session, not per worker: the first worker to ask runs it and leaves the result (a
    pickle) for the others."""
    import hashlib
    import json
    import pickle

    from scenarios.outputs.doctables import fresh_run

    runs = shared_dir(tmp_path_factory) / "runs"
    runs.mkdir(exist_ok=True)
    cache = {}

    def get(name, overrides=None):
        key = json.dumps([name, overrides or {}], sort_keys=True)
        if key not in cache:
            path = runs / (hashlib.sha256(key.encode()).hexdigest()[:32] + ".pickle")
            with exclusive(path.with_suffix(".lock")):
                if path.exists():
                    result = pickle.loads(path.read_bytes())
                else:
                    result = fresh_run(fmu_dir, name, overrides or {})
                    path.with_suffix(".tmp").write_bytes(pickle.dumps(result))
                    path.with_suffix(".tmp").replace(path)  # whole or not there, should the worker die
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
