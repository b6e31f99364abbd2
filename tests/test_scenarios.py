"""Every shipped scenario runs and meets its own expectations; the ballbot command works."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from scenarios.format.scenario import scenario_files
from scenarios.outputs.results import evaluate

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")


@pytest.mark.parametrize("path", scenario_files(), ids=lambda p: p.stem)
def test_scenario_meets_its_expectations(path, scenario_result):
    res = scenario_result(path.stem)
    assert res.scenario.expect, f"{path.name} states no expectations"
    assert res.status != "error", res.message
    _, checks = evaluate(res)
    failed = {k: c for k, c in checks.items() if not c["passed"]}
    assert not failed, failed


RECORD = json.loads((Path(__file__).parent / "data" / "metrics_before_c_core.json").read_text())["metrics"]


def _noisy(path):
    """True if a component of the scenario has a sensor-noise standard deviation > 0."""
    comps = tomllib.loads(path.read_text()).get("components", {}).values()
    return any(k.endswith("_noise") and v for c in comps for k, v in c.get("parameters", {}).items())


@pytest.mark.parametrize(  # scenarios added after the C core have no record
    "path", [p for p in scenario_files() if not _noisy(p) and p.stem in RECORD], ids=lambda p: p.stem
)
def test_metrics_equal_the_record_from_before_the_c_core(path, scenario_result):
    """The C model core changed no physics: every metric of every noise-free scenario equals the
    one recorded with the earlier numba kernels to 1e-9 relative, or 1e-10 absolute for metrics at
    the rounding floor (an estimation error converged to 1e-11 rad/s on signals of order 1: its
    digits are rounding, and any change in the order of operations changes them). Scenarios with sensor noise draw
    from the C core's own generator (xoshiro256**, not numpy's PCG64), so their noise sequence,
    and with it their metrics, differ; they are held to their expectations above."""
    values, _ = evaluate(scenario_result(path.stem))
    for name, before in RECORD[path.stem].items():
        now = values[name]
        assert math.isclose(now, before, rel_tol=1e-9, abs_tol=1e-10), (name, before, now)


BEFORE_NATIVE = json.loads((Path(__file__).parent / "data" / "metrics_before_native.json").read_text())["metrics"]
#: its DisturbanceSchedule's random torque was numpy's PCG64 in the pythonfmu FMU and is the C core's
#: xoshiro256** (seeded by splitmix64 of seed and sample) in the native one: other draws, other metrics
NEW_DRAWS = {"station-ekf-noisy"}


@pytest.mark.parametrize("name", sorted(set(BEFORE_NATIVE) - NEW_DRAWS))
def test_metrics_equal_the_record_from_before_the_native_components(name, scenario_result):
    """The native controller, observer and source FMUs changed no result: every metric of every
    scenario equals the one recorded with their pythonfmu FMUs to 1e-9 relative, or 1e-10 absolute
    at the rounding floor (the geometric observer's C^-1 now comes from the C kernel, one entry an
    ulp from LAPACK's, which moves observer-ballbot's sphere-rate error at 10 s, of order 1e-11
    rad/s, by as much). station-ekf-noisy draws its random torque anew (NEW_DRAWS) and is held to its
    expectations above."""
    values, _ = evaluate(scenario_result(name))
    for metric, before in BEFORE_NATIVE[name].items():
        now = values[metric]
        if isinstance(before, float):
            assert math.isclose(now, before, rel_tol=1e-9, abs_tol=1e-10), (metric, before, now)
        else:
            assert now == before, (metric, before, now)


CSV_RECORD = json.loads((Path(__file__).parent / "data" / "csv_sha256.json").read_text())["sha256"]


@pytest.mark.parametrize("path", scenario_files(), ids=lambda p: p.stem)
def test_every_csv_equals_the_record_bit_for_bit(path, scenario_result, tmp_path):
    """Every recorded sample of every shipped scenario is the one recorded at 87f8e64 (the CSV
    holds each as the repr of its double): a reorganisation changes no bit. A change that means to
    change results writes the new digests into tests/data/csv_sha256.json and says why there; a new
    scenario adds its digest."""
    import hashlib

    from scenarios.outputs.results import write_results

    assert path.stem in CSV_RECORD, f"{path.stem}: no digest in tests/data/csv_sha256.json"
    write_results(scenario_result(path.stem), tmp_path, figures=False)
    assert hashlib.sha256((tmp_path / f"{path.stem}.csv").read_bytes()).hexdigest() == CSV_RECORD[path.stem]


def ballbot(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "scenarios.command.cli", *args], cwd=cwd, capture_output=True, text=True
    )


def test_command_line_list_run_report_validate(tmp_path, fmu_dir):
    out = tmp_path / "results"
    r = ballbot("list", cwd=tmp_path)
    assert r.returncode == 0 and "fall-open-loop" in r.stdout and "5-5-1" in r.stdout
    r = ballbot("--fmus", str(fmu_dir), "validate", cwd=tmp_path)
    assert r.returncode == 0 and "BallbotPlant.fmu: ok" in r.stdout, r.stdout + r.stderr
    r = ballbot("--fmus", str(fmu_dir), "--out", str(out), "run", "fall-open-loop", cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert json.loads((out / "fall-open-loop.json").read_text())["passed"]
    r = ballbot("--out", str(out), "report", cwd=tmp_path)
    assert r.returncode == 0
    report = (out / "report.md").read_text()
    assert "| fall-open-loop | 5-5-1 | stopped | yes |" in report and "fall-open-loop.png" in report


def test_command_line_rejects_a_bad_scenario_before_running(tmp_path, fmu_dir):
    bad = tmp_path / "bad.toml"
    bad.write_text('step = 0\nstop = 1\n[components.plant]\nfmu = "BallbotPlant"\n')
    r = ballbot("--fmus", str(fmu_dir), "--out", str(tmp_path / "r"), "run", "fall-open-loop", str(bad), cwd=tmp_path)
    assert r.returncode == 2 and "bad.toml:1: [step]" in r.stderr
    assert not (tmp_path / "r").exists()  # nothing ran
