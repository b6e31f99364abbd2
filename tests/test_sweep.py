"""Sweeps: identical results serially, on local workers and on a Dask cluster; failures kept."""

import json
import time

import pytest
from conftest import cli_args, gated_scenario, release_gate

from scenarios.format.scenario import ScenarioError
from scenarios.studies.sweeping import SWEEP_DIR, load_sweep, region_of_attraction, run_sweep, write_sweep

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

TINY = """
description = "tiny"
stop = 0.2
pipelines = { smc = "attitude-smc-s2", lqr = "combo-perfect-lqr" }
success = { metric = "min_b3z", min = 0.0 }
[sample]
kind = "grid"
[[vary]]
name = "tilt"
values = [10.0, 70.0]
[[vary]]
name = "direction"
values = [45.0]
[[vary]]
target = "plant.m_b"
values = [12.93, -1.0]
"""


def _same(a, b):
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, fmu_dir):
    path = tmp_path_factory.mktemp("sweep") / "tiny.toml"
    path.write_text(TINY)
    return load_sweep(path, fmu_dir)


def test_serial_local_workers_and_dask_give_identical_rows(tiny, fmu_dir, capsys):
    from distributed import Client, LocalCluster

    serial, t1 = run_sweep(tiny, fmu_dir, workers=1)
    local, t2 = run_sweep(tiny, fmu_dir, workers=2)
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        dask, t3 = run_sweep(tiny, fmu_dir, scheduler=client)
    assert len(serial) == 8 and _same(serial, local) and _same(serial, dask)
    with capsys.disabled():
        print(
            f"\n  tiny sweep, 8 runs: serial {8 / t1:.2f} runs/s, 2 local workers {8 / t2:.2f} runs/s "
            f"(with process start-up), Dask LocalCluster {8 / t3:.2f} runs/s"
        )


def test_failed_runs_are_rows_with_their_error(tiny, fmu_dir, tmp_path):
    rows, seconds = run_sweep(tiny, fmu_dir, workers=1)
    bad = [r for r in rows if r["plant.m_b"] == -1.0]
    assert len(bad) == 4 and all(r["status"] == "error" and "'m_b' must be > 0" in r["message"] for r in bad)
    assert not any(r["success"] for r in bad)
    good = {(r["pipeline"], r["tilt"]): r["success"] for r in rows if r["plant.m_b"] == 12.93}
    assert good[("smc", 10.0)] and good[("lqr", 10.0)]
    summary, figures = write_sweep(tiny, rows, seconds, tmp_path, "serial")
    assert len(summary["failed_runs"]) == 4 and (tmp_path / "tiny.csv").read_text().count("\n") == 9
    assert figures and figures[0].stat().st_size > 10000


def test_region_of_attraction_stops_at_the_first_failure():
    rows = [
        {"pipeline": "a", "tilt": t, "direction": 0.0, "success": ok, "status": "ok"}
        for t, ok in ((0.0, True), (10.0, True), (20.0, False), (30.0, True))
    ]
    assert region_of_attraction(rows, None) == ({"a": {0.0: 10.0}}, {})


def test_a_run_without_an_outcome_cuts_the_region_of_attraction_and_is_marked():
    """A killed run is neither recovered nor fallen: the boundary found below it is a lower bound,
    and the summary names the run that cut it."""
    rows = [
        {"pipeline": "a", "tilt": t, "direction": d, "success": ok, "status": st, "message": m}
        for d in (0.0, 90.0)
        for t, ok, st, m in (
            (0.0, True, "ok", ""),
            (10.0, False, "failed", "worker died: signal 9"),
            (20.0, True, "ok", ""),
            (30.0, False, "stopped", ""),
        )
    ]
    rows[-3:] = [dict(r, status="ok", success=True) for r in rows[-3:-1]] + [rows[-1]]  # direction 90: no fault
    roa, cut = region_of_attraction(rows, None)
    assert roa == {"a": {0.0: 0.0, 90.0: 20.0}}
    assert cut == {"a": {0.0: {"tilt": 10.0, "message": "worker died: signal 9"}}}


@pytest.mark.parametrize(
    "text, pattern",
    [
        ('pipelines = { a = "no-such-scenario" }\n[[vary]]\nname = "tilt"\nvalues = [1.0]\n', "unknown scenario"),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[[vary]]\ntarget = "plant.mass"\nvalues = [1.0]\n',
            "has no 'plant.mass'",
        ),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[[vary]]\nname = "yaw"\nvalues = [1.0]\n',
            "name = one of tilt, direction",
        ),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[sample]\nkind = "random"\n[[vary]]\ntarget = "plant.m_b"\ndist = "uniform"\nspread = 0.1\n',
            "needs n >= 1",
        ),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[sample]\nkind = "random"\nn = 3\n[[vary]]\ntarget = "plant.m_b"\n',
            "needs values or dist",
        ),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[sample]\nkind = "random"\nn = 3\n[[vary]]\ntarget = "plant.m_b"\n'
            'dist = "uniform"\n',
            "needs a spread in",
        ),
        (
            'pipelines = { a = "attitude-smc-s2" }\n[[vary]]\nname = "tilt"\nvalues = ["steep"]\n',
            "takes finite numbers",
        ),
        ('pipelines = { a = "attitude-smc-s2" }\n[[vary]]\ntarget = "plant.seed"\nvalues = [1.5]\n', "is an Integer"),
        (
            'stop = 0.0005\npipelines = { a = "attitude-smc-s2" }\n[[vary]]\nname = "tilt"\nvalues = [1.0]\n',
            "shorter than one step",
        ),
    ],
)
def test_sweep_spec_errors(tmp_path, fmu_dir, text, pattern):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=pattern):
        load_sweep(p, fmu_dir)


def test_shipped_sweeps_validate(fmu_dir):
    assert len(load_sweep(SWEEP_DIR / "roa-attitude.toml", fmu_dir).samples) == 18 * 12 * 2
    mc = load_sweep(SWEEP_DIR / "mc-uncertainty.toml", fmu_dir)
    assert len(mc.samples) == 200 and len(mc.pipelines) == 5
    j = [(s["plant.j_b[1]"], s["plant.j_b[2]"], s["plant.j_b[3]"]) for s in mc.samples]
    assert all(a <= b + c and b <= a + c for a, b, c in j)  # one factor keeps them physical


LONG = TINY.replace("stop = 0.2", "stop = 8.0").replace("values = [12.93, -1.0]", "values = [12.93, 13.0]")


def _sweep_cli(spec, fmu_dir, out, *extra):
    import subprocess

    return subprocess.Popen(
        cli_args(str(fmu_dir), str(out), "sweep", str(spec), "--workers", "2", *extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _journal_lines(path):
    return len(path.read_text().splitlines()) if path.exists() else 0


def _wait(cond, seconds=120):
    import time

    end = time.time() + seconds
    while not cond() and time.time() < end:
        time.sleep(0.05)
    assert cond()


def test_a_killed_worker_is_a_failed_run_and_the_sweep_finishes(tmp_path, gate_fmu_dir, monkeypatch):
    """SIGKILL a worker while it certainly holds a run (a Gate holds every run at its first step,
    tests/fmus/gate.py, and says which process holds it): that run is a failed row, "worker died",
    and the sweep goes on with a new worker. The other runs are released as they come."""
    import csv
    import os
    import signal
    import threading

    gate = tmp_path / "gate"
    gate.mkdir()
    monkeypatch.setenv("BALLBOT_TEST_GATE", str(gate))  # every run held (the workers inherit it)
    monkeypatch.delenv("BALLBOT_TEST_GATE_AT", raising=False)
    spec = tmp_path / "long.toml"
    spec.write_text(LONG.replace('smc = "attitude-smc-s2"', f'smc = "{gated_scenario(tmp_path, "attitude-smc-s2")}"'))
    p = _sweep_cli(spec, gate_fmu_dir, tmp_path / "r")
    journal = tmp_path / "r" / "sweeps" / "long.runs.jsonl"
    _wait(lambda: any(gate.glob("held-*")))
    held = next(gate.glob("held-*"))
    os.kill(int(held.name.rsplit("-", 1)[1]), signal.SIGKILL)
    held.unlink()

    def release():  # every later run, until the sweep ends
        while p.poll() is None:
            release_gate(gate)
            time.sleep(0.02)

    releaser = threading.Thread(target=release, daemon=True)
    releaser.start()
    _, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr
    rows = list(csv.DictReader(open(tmp_path / "r" / "sweeps" / "long.csv")))
    assert len(rows) == 8  # every run has its row
    died = [r for r in rows if r["status"] == "failed"]
    assert len(died) == 1 and died[0]["message"] == "worker died: signal 9" and died[0]["success"] == "False"
    assert all(r["status"] == "ok" for r in rows if r not in died)
    assert not journal.exists()
    summary = json.loads((tmp_path / "r" / "sweeps" / "long.json").read_text())
    assert summary["runs_without_outcome"] == 1  # left out of the success rates
    assert set(summary["success_rate"].values()) == {1.0}
    ((key, by_dir),) = summary["region_of_attraction_cut_by_runs_without_outcome"].items()
    assert key.startswith(died[0]["pipeline"]) and list(by_dir.values())[0]["message"] == "worker died: signal 9"


def test_a_run_past_the_timeout_is_stopped_and_recorded(tmp_path, gate_fmu_dir, monkeypatch):
    """A run that cannot finish (a Gate holds it at its first step, tests/fmus/gate.py, and nothing
    releases it) is stopped at the timeout and recorded as failed, whatever the machine's speed.
    Should the timeout never fire, the gate is released after 120 s and the runs end "ok": the
    test fails, it does not hang."""
    import threading

    gate = tmp_path / "gate"
    gate.mkdir()
    monkeypatch.setenv("BALLBOT_TEST_GATE", str(gate))  # every run held (the workers inherit it)
    monkeypatch.delenv("BALLBOT_TEST_GATE_AT", raising=False)
    spec = tmp_path / "held.toml"
    spec.write_text(
        f'description = "held"\nstop = 0.2\npipelines = {{ held = "{gated_scenario(tmp_path)}" }}\n'
        'success = { metric = "min_b3z", min = 0.0 }\n[sample]\nkind = "grid"\n'
        '[[vary]]\ntarget = "plant.m_b"\nvalues = [12.93, 13.0]\n'
    )
    guard = threading.Timer(120.0, lambda: [release_gate(gate) for _ in range(10)])
    guard.start()
    try:
        rows, _ = run_sweep(load_sweep(spec, gate_fmu_dir), gate_fmu_dir, workers=2, timeout=0.5)
    finally:
        guard.cancel()
    assert len(rows) == 2 and all(r["status"] == "failed" for r in rows), rows
    assert all(r["message"] == "timeout: the run took longer than 0.5 s" for r in rows)


def test_an_interrupted_sweep_resumed_gives_the_uninterrupted_csv(tmp_path, gate_fmu_dir, monkeypatch):
    """SIGINT while the second pipeline's runs are held (a Gate, tests/fmus/gate.py: they cannot
    finish before it), then --resume: only the missing runs run, and the CSV is the uninterrupted one."""
    import signal

    gate = tmp_path / "gate"
    gate.mkdir()
    spec = tmp_path / "long.toml"
    spec.write_text(
        LONG.replace('lqr = "combo-perfect-lqr"', f'lqr = "{gated_scenario(tmp_path, "combo-perfect-lqr")}"')
    )
    whole = _sweep_cli(spec, gate_fmu_dir, tmp_path / "whole")  # no BALLBOT_TEST_GATE: the gate does nothing
    assert whole.wait(timeout=300) == 0
    monkeypatch.setenv("BALLBOT_TEST_GATE", str(gate))  # every lqr run held (the workers inherit it)
    monkeypatch.delenv("BALLBOT_TEST_GATE_AT", raising=False)
    p = _sweep_cli(spec, gate_fmu_dir, tmp_path / "part")
    monkeypatch.delenv("BALLBOT_TEST_GATE")
    journal = tmp_path / "part" / "sweeps" / "long.runs.jsonl"
    _wait(lambda: _journal_lines(journal) >= 2 and any(gate.glob("held-*")))
    p.send_signal(signal.SIGINT)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 130 and "--resume" in stderr and "Traceback" not in stderr, stderr
    kept = _journal_lines(journal)
    assert 2 <= kept < 8 and not (tmp_path / "part" / "sweeps" / "long.csv").exists()
    resumed = _sweep_cli(spec, gate_fmu_dir, tmp_path / "part", "--resume")
    _, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr
    assert f"{8 - kept}/{8 - kept} runs" in stderr  # only the missing runs ran
    assert (tmp_path / "part" / "sweeps" / "long.csv").read_text() == (
        tmp_path / "whole" / "sweeps" / "long.csv"
    ).read_text()


def test_bad_worker_and_timeout_options_are_refused(tmp_path):
    import subprocess
    import sys

    for option in (["--workers", "0"], ["--workers", "-2"], ["--timeout", "0"], ["--timeout", "nan"]):
        r = subprocess.run(
            [sys.executable, "-m", "scenarios.command.cli", "sweep", "roa-attitude", *option],
            cwd=tmp_path,
            capture_output=True,
            text=True,
        )
        assert r.returncode == 2 and "must be a positive" in r.stderr, (option, r.stderr)
