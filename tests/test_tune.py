"""Automatic gain tuning (``ballbot tune``, scenarios.studies.tuning): validation, determinism, resume
after a kill, and tune-smc-s2 finding better gains that hold on held-out draws (issue: from
Python and Jupyter, must-shows 3 and 4)."""

import csv
import json
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import cli_args, gated_scenario

import scenarios
from scenarios.format.scenario import ScenarioError, load_scenario
from scenarios.studies.tuning import TUNE_DIR, load_tune

#: the gains of station-smc-s2 (thesis section 5-5-4)
THESIS_GAINS = {
    "ctrl.alpha_S": 3.0,
    "ctrl.k": 30.0,
    "ctrl.eta": 50.0,
    "ctrl.Delta": 0.05,
    "ctrl.C_p": 4.0,
    "ctrl.C_d": 2.0,
}

SMALL = """description = "two position gains over two robots"
scenario = "station-smc-s2"
stop = {stop}
trials = {trials}
seed = {seed}
startup_trials = 3
holdout = {{ n = 2, seed = 9 }}
objective = {{ settling = 1.0, effort = 0.5 }}
constraints = [{{ metric = "min_b3z", min = 0.5 }}, {{ metric = "chatter", max = 2.0 }}]
[[gains]]
target = "ctrl.C_p"
low = 1.0
high = 16.0
log = true
[[gains]]
target = "ctrl.C_d"
low = 0.5
high = 8.0
[sample]
kind = "random"
n = 2
seed = 1
[[vary]]
target = "plant.m_b"
dist = "uniform"
spread = 0.3
"""


def small(tmp_path, name="small", stop=5.0, trials=6, seed=3):
    path = tmp_path / f"{name}.toml"
    path.write_text(SMALL.format(stop=stop, trials=trials, seed=seed))
    return path


def trials_of(out, name="small"):
    with open(out / "tune" / f"{name}.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    "change, says",
    [
        (("trials = 6", "trials = 1"), r"\[trials\] trials must be an integer >= 2"),
        (("seed = 1\n", "seed = 1\nn_jobs = 2\n"), r"\[sample.n_jobs\] \[sample\] takes kind, n and seed"),
        (
            ('target = "ctrl.C_p"', 'target = "ctrl.C_q"'),
            r"\[gains\[0\].target\] scenario 'station-smc-s2' has no 'ctrl.C_q'",
        ),
        (('target = "ctrl.C_p"', 'target = "ctrl.law"'), r"\[gains\[0\].target\] 'ctrl.law' is not a Real parameter"),
        (
            ("low = 1.0\nhigh = 16.0", "low = 5.0\nhigh = 16.0"),
            r"\[gains\[0\]\] the scenario's own ctrl.C_p = 4 lies outside \[5, 16\]",
        ),
        (("low = 0.5\nhigh = 8.0", "low = 8.0\nhigh = 0.5"), r"\[gains\[1\]\] give finite bounds low < high"),
        (
            ("low = 1.0\nhigh = 16.0\nlog = true", "low = -1.0\nhigh = 16.0\nlog = true"),
            r"\[gains\[0\].log\] log = true needs low > 0",
        ),
        (("settling = 1.0", "settle = 1.0"), r"\[objective.settle\] scenario 'station-smc-s2' has no metric 'settle'"),
        (("effort = 0.5", "effort = -0.5"), r"\[objective.effort\] a weight is a positive number"),
        (("seed = 9", "seed = 1"), r"\[holdout.seed\] the held-out draws need a seed of their own"),
        (('kind = "random"', 'kind = "grid"'), r"\[sample.kind\] the draws are a random sample"),
        (('target = "plant.m_b"', 'target = "ctrl.C_d"'), r"\[gains\] 'ctrl.C_d' is both a gain and a varied draw"),
        (
            ('metric = "chatter"', 'metric = "chat"'),
            r"\[constraints.metric\] scenario 'station-smc-s2' has no metric 'chat'",
        ),
        (("constraints = [", "constraint = ["), r"\[constraint\] unknown key 'constraint'"),
        (
            ('target = "ctrl.C_d"', 'target = "ctrl.C_p"'),
            r"\[gains\] the gains are distinct parameters of one component",
        ),
        (
            ('target = "ctrl.C_d"\nlow = 0.5\nhigh = 8.0', 'target = "plant.l"\nlow = 0.01\nhigh = 10.0'),
            r"\[gains\] the gains are distinct parameters of one component",
        ),
        (
            ("[sample]\n", "[[sample]]\n"),
            r"\[sample.kind\] the draws are a random sample",
        ),
        (("stop = 5.0", "stop = 5.0\nworkers = 2"), r"\[workers\] unknown key 'workers'"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_file_and_key(fmu_dir, tmp_path, change, says):
    path = small(tmp_path)
    text = path.read_text()
    assert change[0] in text
    path.write_text(text.replace(change[0], change[1], 1))
    with pytest.raises(ScenarioError, match=says) as e:
        load_tune(path, fmu_dir)
    assert str(path) in str(e.value)


def test_the_shipped_spec_is_valid_and_starts_from_the_thesis_gains(fmu_dir):
    spec = load_tune(TUNE_DIR / "tune-smc-s2.toml", fmu_dir)
    own = {g.target: g.baseline for g in spec.gains}
    assert own == THESIS_GAINS
    assert (spec.trials, len(spec.draws.samples), len(spec.holdout.samples)) == (60, 50, 200)
    assert spec.draws.samples[0]["plant.m_b"] != spec.holdout.samples[0]["plant.m_b"]  # other robots


@pytest.mark.slow  # runs studies
def test_same_seed_same_trials_and_another_seed_other_trials(fmu_dir, tmp_path):
    """Trial 0 is the scenario's own gains (J = the sum of the weights); the same seed repeats every
    trial and value, another seed proposes other gains."""
    runs = []
    for out, seed in (("a", 3), ("b", 3), ("c", 4)):
        (tmp_path / out).mkdir()
        scenarios.tune(small(tmp_path / out, seed=seed), out=tmp_path / out, workers=1, fmus=fmu_dir)
        runs.append(trials_of(tmp_path / out))
    a, b, c = runs
    assert a == b
    assert (a[0]["ctrl.C_p"], a[0]["ctrl.C_d"], float(a[0]["value"])) == ("4.0", "2.0", 1.5)
    assert {r["ctrl.C_p"] for r in a} & {r["ctrl.C_p"] for r in c} == {"4.0"}  # only the baseline in common
    assert len({r["ctrl.C_p"] for r in a}) == len(a)  # no trial repeated


@pytest.mark.slow  # runs studies
def test_a_study_cut_in_its_first_trial_resumes_with_the_baseline(fmu_dir, tmp_path):
    """A kill during trial 0 leaves it RUNNING; --resume marks it failed and runs the scenario's own
    gains again as the baseline, not a random proposal."""
    from scenarios.studies.tuning import _ask, open_study

    spec = load_tune(small(tmp_path), fmu_dir)
    (tmp_path / "tune").mkdir()
    storage = open_study(spec, tmp_path / "tune" / "small.db", False, fmu_dir)
    _ask(spec, storage, 0)  # trial 0 asked, never told: what a SIGKILL leaves
    result = scenarios.tune(spec, out=tmp_path, resume=True, workers=1, fmus=fmu_dir)
    assert result.trials[0]["gains"] == {"ctrl.C_p": 4.0, "ctrl.C_d": 2.0} and result.trials[0]["number"] == 1
    assert [s for _, s in _db_trials(tmp_path / "tune" / "small.db")][:2] == ["FAIL", "COMPLETE"]


def _best_in_the_database_is(best, db, spec):
    """The best trial read from optuna's SQLite file by SQL (not through optuna or the result): of
    the completed trials whose constraint (the unbalanced draws) is 0, the least value, the earliest
    among equals; its gains are its stored parameters; and its value is J = sum w_m m / m_0 of its
    stored metric means against trial 0's."""
    with sqlite3.connect(db) as c:
        rows = c.execute(
            "select t.number, v.value, t.trial_id from trials t join trial_values v on v.trial_id = t.trial_id"
            " where t.state = 'COMPLETE' order by t.number"
        ).fetchall()
        attrs = dict(c.execute("select trial_id, value_json from trial_user_attributes where key = 'stats'"))
        params = c.execute("select trial_id, param_name, param_value from trial_params").fetchall()
    stats = {n: json.loads(attrs[i]) for n, _, i in rows}
    feasible = [(v, n) for n, v, _ in rows if stats[n]["balanced"] == stats[n]["draws"]]
    value, number = min(feasible)
    trial_id = next(i for n, _, i in rows if n == number)
    assert (best["number"], best["value"]) == (number, value)
    assert best["gains"] == {name: v for i, name, v in params if i == trial_id}
    base = stats[rows[0][0]]
    J = sum(w * stats[number][m]["mean"] / base[m]["mean"] for m, w in spec.objective.items())
    assert value == pytest.approx(J, rel=1e-12)


@pytest.mark.slow  # runs studies
def test_the_best_gains_are_a_parameter_set_a_scenario_names(fmu_dir, tmp_path):
    result = scenarios.tune(small(tmp_path), out=tmp_path, workers=1, fmus=fmu_dir)
    best = result.best
    _best_in_the_database_is(best, tmp_path / "tune" / "small.db", result.spec)
    gains = tmp_path / "tune" / "small.toml"
    scenario = (scenarios.api.scenario_path("station-smc-s2")).read_text()
    scenario = scenario.replace(
        'parameter_set = "table5-1-nominal"\nparameters = { law', f'parameter_set = "{gains}"\nparameters = {{ law', 1
    )
    scenario = scenario.replace(", C_p = 4.0, C_d = 2.0 }", " }")
    path = tmp_path / "tuned.toml"
    path.write_text(scenario)
    sc = load_scenario(path, fmu_dir)
    assert sc.components["ctrl"].parameters["C_p"] == best["gains"]["ctrl.C_p"]
    assert sc.components["ctrl"].parameters["C_d"] == best["gains"]["ctrl.C_d"]
    path.write_text(scenario.replace(f'parameter_set = "{gains}"', "parameter_set = []"))
    with pytest.raises(ScenarioError, match=r"\[components.ctrl.parameter_set\] an empty list of parameter sets"):
        load_scenario(path, fmu_dir)
    path.write_text(scenario)
    gains.write_text("C_q = 1.0\n")
    with pytest.raises(
        ScenarioError,
        match=r"tuned.toml:\d+: \[components.ctrl.parameter_set\] FMU 'GeometricController' has no parameter"
        r" 'C_q'.*small.toml",
    ):
        load_scenario(path, fmu_dir)
    summary = json.loads((tmp_path / "tune" / "small.json").read_text())
    assert summary["best"]["number"] == best["number"] and summary["trials"] == 6
    assert (tmp_path / "tune" / "small-convergence.png").stat().st_size > 10_000


def _db_trials(db):
    with sqlite3.connect(db) as c:
        return c.execute("select number, state from trials order by number").fetchall()


def _tune_cli(fmus, out, spec, *extra, gate=None, held_run=None):
    """``ballbot tune SPEC --workers 1 EXTRA`` as a child process; with ``gate``, its Gate components
    hold run number ``held_run`` (tests/fmus/gate.py) until released or killed."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("BALLBOT_TEST_GATE")}
    if gate is not None:
        env |= {"BALLBOT_TEST_GATE": str(gate), "BALLBOT_TEST_GATE_AT": str(held_run)}
    cmd = cli_args(fmus, out, "tune", str(spec), "--workers", "1", *extra)
    with open(f"{out}.stderr", "a") as err:  # a file, never a full pipe that would block the child
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)


def _ended(proc, out):
    """The child's exit code and its stderr."""
    code = proc.wait()
    return code, Path(f"{out}.stderr").read_text()


def _wait_until_held(gate, proc, run):
    """Block until the child's Gate writes that it holds run ``run`` (the file, not a clock, decides;
    the 300 s bound only turns a child that never gets there into a failure)."""
    end = time.monotonic() + 300
    while not list(gate.glob(f"held-{run}-*")):
        assert proc.poll() is None, f"the child ended before run {run} (exit code {proc.returncode})"
        assert time.monotonic() < end, f"run {run} was never held"
        time.sleep(0.02)


def _resume_checks(before, after, trials):
    """After --resume: the completed trials are kept (not run again), the cut one is marked failed
    once, and ``trials`` complete."""
    complete_before = [n for n, s in before if s == "COMPLETE"]
    assert after[: len(complete_before)] == [(n, "COMPLETE") for n in complete_before]
    assert [s for _, s in after].count("FAIL") == 1 and after[len(before) - 1] == (before[-1][0], "FAIL")
    assert [s for _, s in after].count("COMPLETE") == trials


def _same_study(whole, cut):
    """The two studies' trials (numbers aside: the cut trial shifts them), best and held-out check."""
    drop = lambda rows: [{k: v for k, v in r.items() if k != "trial"} for r in rows]  # noqa: E731
    assert drop(trials_of(cut)) == drop(trials_of(whole))
    a, b = (json.loads((o / "tune" / "small.json").read_text()) for o in (whole, cut))
    assert a["best"]["gains"] == b["best"]["gains"] and a["best"]["value"] == b["best"]["value"]
    assert a["holdout"] == b["holdout"]


@pytest.mark.slow
def test_a_killed_study_resumes_without_repeating_a_trial_and_ends_as_an_uninterrupted_one(gate_fmu_dir, tmp_path):
    """Must-show 4: SIGKILL ``ballbot tune`` during a trial, then ``--resume``: the completed trials
    stay, the cut one is marked failed and proposed again, and the final trials and best equal
    those of an uninterrupted run with the same seed. The kill is certain to fall in trial 3: the
    scenario carries a Gate (tests/fmus/gate.py) that, in the child alone, holds run 7 (trial 3's
    first draw: 2 draws a trial) until the test has killed it."""
    spec = small(tmp_path, stop=6.0, trials=8)
    spec.write_text(spec.read_text().replace('"station-smc-s2"', f'"{gated_scenario(tmp_path)}"', 1))
    whole, cut, gate = tmp_path / "whole", tmp_path / "cut", tmp_path / "gate"
    gate.mkdir()
    code, err = _ended(_tune_cli(gate_fmu_dir, whole, spec), whole)
    assert code == 0, err
    proc = _tune_cli(gate_fmu_dir, cut, spec, gate=gate, held_run=7)
    _wait_until_held(gate, proc, 7)
    before = _db_trials(cut / "tune" / "small.db")
    assert before == [(0, "COMPLETE"), (1, "COMPLETE"), (2, "COMPLETE"), (3, "RUNNING")]
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL and _db_trials(cut / "tune" / "small.db") == before
    code, err = _ended(_tune_cli(gate_fmu_dir, cut, spec, "--resume"), cut)
    assert code == 0, err
    _resume_checks(before, _db_trials(cut / "tune" / "small.db"), 8)
    _same_study(whole, cut)
    none = subprocess.run(cli_args(gate_fmu_dir, tmp_path / "none", "tune", str(spec), "--resume"), capture_output=True)
    assert none.returncode == 2


#: tune-smc-s2 as shipped, scaled down for the tests: `ballbot docs --check` reruns the shipped
#: study (60 trials of 50 draws, 200 held out) and compares its table and gains with the docs'
SCALED = {"trials = 60": "trials = 6", "startup_trials = 5": "startup_trials = 3",
          "holdout = { n = 200, seed = 7 }": "holdout = { n = 4, seed = 7 }", "n = 50\n": "n = 4\n"}  # fmt: skip


@pytest.fixture(scope="module")
def scaled_tune(fmu_dir, tmp_path_factory):
    """tune-smc-s2 with its gains, bounds, objective, constraints and draws, over 6 trials of 4
    draws and 4 held-out draws."""
    out = tmp_path_factory.mktemp("tune")
    text = (TUNE_DIR / "tune-smc-s2.toml").read_text()
    for a, b in SCALED.items():
        assert text.count(a) == 1, a
        text = text.replace(a, b)
    (out / "tune-smc-s2.toml").write_text(text)
    return scenarios.tune(out / "tune-smc-s2.toml", out=out, workers=2, fmus=fmu_dir), out


def _direct_means(result, gains, fmu_dir):
    """The objective's metrics averaged over the held-out draws, each run on its own through
    scenarios.run with ``gains`` and the draw as overrides (not through the study's sweep)."""
    spec = result.spec
    runs = [
        scenarios.run(spec.scenario, set={**gains, **draw}, stop=spec.holdout.stop, fmus=fmu_dir).metrics
        for draw in spec.holdout.samples
    ]
    return {m: sum(r[m] for r in runs) / len(runs) for m in spec.objective}


@pytest.mark.slow
def test_tune_smc_s2_scaled_down_keeps_every_draw_balanced_and_its_held_out_means_are_those_of_direct_runs(
    scaled_tune, fmu_dir
):
    """The shipped study's machinery on its own spec, scaled down: trial 0 is the thesis gains, the
    best trial keeps every draw balanced, and the held-out statistics (and so the improvement the
    table reports) are the means of runs of the held-out draws made one by one through the API.
    The shipped study's own figures (60 trials: settling 20 % lower, effort lower, on 50 and 200
    draws) are checked by `ballbot docs --check`, which reruns it."""
    result, out = scaled_tune
    assert len(result.trials) == 6 and result.spec.seed == 2026 and len(result.spec.holdout.samples) == 4
    assert result.baseline["number"] == 0 and result.baseline["gains"] == THESIS_GAINS
    assert result.best["stats"]["balanced"] == result.best["stats"]["draws"] == 4
    best = _direct_means(result, result.best["gains"], fmu_dir)
    base = _direct_means(result, THESIS_GAINS, fmu_dir)
    for m in result.spec.objective:
        assert result.holdout["best"][m]["mean"] == pytest.approx(best[m], rel=1e-12), m
        assert result.holdout["baseline"][m]["mean"] == pytest.approx(base[m], rel=1e-12), m
        assert result.improvement("holdout")[m] == pytest.approx(1 - best[m] / base[m], rel=1e-9), m
    gains = (out / "tune" / "tune-smc-s2.toml").read_text()
    assert all(f"{t.partition('.')[2]} = {v!r}" in gains for t, v in result.best["gains"].items())
    assert f"tuned (trial {result.best['number']}) | 4 tuning | 4/4 |" in (out / "tune" / "tune-smc-s2.md").read_text()


def test_the_command_names_an_unknown_spec_and_a_study_that_is_not_there(fmu_dir, tmp_path, capsys):
    from scenarios.command.cli import main

    assert main(["--fmus", str(fmu_dir), "--out", str(tmp_path), "tune", "tune-smc-s3"]) == 2
    err = capsys.readouterr().err
    assert "unknown tune spec 'tune-smc-s3'" in err and "did you mean tune-smc-s2?" in err
    assert main(["--fmus", str(fmu_dir), "--out", str(tmp_path), "tune", str(small(tmp_path)), "--resume"]) == 2
    assert "--resume: no study" in capsys.readouterr().err


@pytest.mark.slow  # runs studies
def test_a_baseline_that_never_settles_is_an_error_naming_the_metric_not_an_endless_study(fmu_dir, tmp_path):
    """Stopped at 1 s the thesis gains never settle: trial 0's mean settling time is infinite and
    cannot be the baseline of J; the study ends at once with an error naming the metric."""
    with pytest.raises(
        ScenarioError, match=r"\[objective.settling\] the scenario's own gains give mean settling = inf"
    ):
        scenarios.tune(small(tmp_path, stop=1.0), out=tmp_path, workers=1, fmus=fmu_dir)
    assert [s for _, s in _db_trials(tmp_path / "tune" / "small.db")] == ["FAIL"]


def test_the_study_hash_covers_the_parameter_set_files_the_scenario_names(fmu_dir, tmp_path, monkeypatch):
    """--resume refuses a study made before a parameter-set file of its scenario changed: the file
    the scenario read (relative to the scenario file) is in the hash, and its edit changes it."""
    monkeypatch.setattr("scenarios.studies.sweeping.SCENARIO_DIR", tmp_path)  # where the spec finds "named"
    gains = tmp_path / "gains" / "first.toml"
    gains.parent.mkdir()
    gains.write_text("C_p = 4.0\n")
    scenario = scenarios.api.scenario_path("station-smc-s2").read_text()
    scenario = scenario.replace(
        'parameter_set = "table5-1-nominal"\nparameters = { law',
        'parameter_set = ["table5-1-nominal", "gains/first.toml"]\nparameters = { law',
        1,
    ).replace(", C_p = 4.0,", ",")
    (tmp_path / "named.toml").write_text(scenario)
    named = load_scenario(tmp_path / "named.toml", fmu_dir)
    assert [f for c in named.components.values() for f in c.parameter_files] == [gains]
    spec = small(tmp_path).read_text().replace('scenario = "station-smc-s2"', 'scenario = "named"')
    (tmp_path / "spec.toml").write_text(spec)
    tune_spec = load_tune(tmp_path / "spec.toml", fmu_dir)
    before = tune_spec.digest(fmu_dir)
    assert tune_spec.digest(fmu_dir) == before
    gains.write_text("C_p = 4.5\n")
    assert tune_spec.digest(fmu_dir) != before
