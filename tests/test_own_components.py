"""Your own FMUs in a scenario: a controller FMU built outside the project's build list (with
pythonfmu's own command, no project code inside) balances the plant; a component FMU is checked
against its model description before the run (issue: outside use, must-show 2)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import write_scenario

from scenarios.format.scenario import ScenarioError, load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "state_feedback.py"
LOOP = """description = "A state-feedback FMU of a user's own balances the plant from 5 deg"
step = 0.001
stop = 5.0
record_step = 0.005
record = ["plant.b3", "plant.p", "mine.tau"]
connections = [["plant", "mine"], ["mine", "plant"]]

[components.mine]
fmu = "{fmu}"
parameters = {{ K = {K} }}

[components.plant]
fmu = "BallbotPlant"
parameter_set = "table5-1-nominal"
parameters = {{ theta0 = [0.0872664626, 0.0, 0.0] }}
inputs = {{ tau_dist = [0.0, 0.0, 0.0] }}

[metrics]
min_b3z = {{ fn = "min", signal = "plant.b3[3]" }}
final_b3z = {{ fn = "final", signal = "plant.b3[3]" }}
final_position = {{ fn = "final_error", signals = "plant.p" }}

[expect]
min_b3z = {{ min = 0.985 }}
final_b3z = {{ min = 0.9999 }}
final_position = {{ max = 0.01 }}
"""


@pytest.fixture(scope="module")
def own_fmu(tmp_path_factory):
    """docs/examples/state_feedback.py built by ``pythonfmu build`` into a folder of the user's."""
    d = tmp_path_factory.mktemp("my_fmus")
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(EXAMPLE), "-d", str(d)], check=True, capture_output=True
    )
    return d / "StateFeedback.fmu"


def _gain():
    """The LQR gain of the linear pipeline's design at the loop's 1 ms (controller.linear)."""
    from controller.linear import LqrDesign, LqrWeights
    from plant import BallbotParams

    return LqrDesign(BallbotParams(), 0.001, LqrWeights()).K.tolist()


def test_the_example_is_a_valid_fmu(own_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(own_fmu)) == []


def test_a_controller_fmu_from_outside_the_build_balances_the_plant(own_fmu, fmu_dir, tmp_path):
    spec = write_scenario(tmp_path, LOOP.format(fmu=own_fmu, K=_gain()), name="mine")
    r = subprocess.run(
        [
            str(Path(sys.executable).parent / "ballbot"),
            "run",
            str(spec),
            "--fmus",
            str(fmu_dir),
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    summary = json.loads((tmp_path / "r" / "mine.json").read_text())
    assert r.returncode == 0 and summary["passed"], (r.stdout, r.stderr)
    assert summary["metrics"]["min_b3z"] > 0.995 and summary["metrics"]["final_position"] < 0.01


def test_an_fmu_file_is_found_relative_to_the_scenario(own_fmu, fmu_dir, tmp_path):
    (tmp_path / "fmus").mkdir()
    (tmp_path / "fmus" / own_fmu.name).write_bytes(own_fmu.read_bytes())
    sc = load_scenario(write_scenario(tmp_path, LOOP.format(fmu="fmus/StateFeedback.fmu", K=_gain())), fmu_dir)
    assert sc.components["mine"].fmu == tmp_path / "fmus" / "StateFeedback.fmu"


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda t, f: t.replace('"plant", "mine"]', '"plant.b3", "mine.tau"]'),
            r"'mine.tau\[1\]' is not an input \(causality output\)",
        ),
        (
            lambda t, f: t.replace("K = ", "Kp = "),
            r"FMU 'StateFeedback' has no parameter 'Kp\[1,1\]'; did you mean 'K\[1,1\]'",
        ),
        (
            lambda t, f: t.replace("[components.mine]", "[components.mine]\ninputs = { dummy = 1.0 }"),
            r"has no input 'dummy'",
        ),
        (
            lambda t, f: t.replace('fmu = "BallbotPlant"', f'fmu = "{f / "fmi3" / "BallbotPlant.fmu"}"'),
            r"BallbotPlant.fmu is FMI 3.0 .*: the master runs FMI 2.0 co-simulation FMUs",
        ),
    ],
)
def test_an_fmu_of_your_own_is_checked_against_its_model_description(own_fmu, fmu_dir, tmp_path, change, message):
    import re

    text = change(LOOP.format(fmu=own_fmu, K=_gain()), own_fmu if "FMI 3" not in message else fmu_dir)
    with pytest.raises(ScenarioError) as err:
        load_scenario(write_scenario(tmp_path, text), fmu_dir)
    assert re.search(message, str(err.value)), str(err.value)
