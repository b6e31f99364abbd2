"""The omni-wheel ripple (plant) and its canceller (controller/ripple.py, docs/ripple.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.ripple import RippleCanceller, RippleParams, ripple_outputs
from plant import BallbotModel, BallbotParams, InitialState
from plant._core import lib
from plant.system import OUTPUTS, BallbotPlant
from scenarios.format.spectrum import peak_frequencies, spectrogram, wheel_frequencies
from scenarios.outputs.results import evaluate

#: the ripple of circle-ripple, station-smc-s2-ripple and linear-robot-like-ripple
AMPLITUDE, PHASE = 1.5, np.array([0.4, 2.1, -1.3])


def _ripple(model, phi):
    out = np.empty(model.n_wheels)
    lib.bb_ripple_torque(model.ref, np.ascontiguousarray(phi, float).ctypes.data, out.ctypes.data)
    return out


def test_each_wheel_adds_its_own_phase_and_second_harmonic():
    p = BallbotParams(ripple_amplitude=0.3, ripple_switches=10.0, ripple_phase=(0.1, -2.0, 3.0))
    p = p.with_(ripple_amplitude2=0.05, ripple_phase2=(0.5, 0.0, -1.0))
    phi = np.array([0.37, -1.2, 5.5])
    expected = 0.3 * np.sin(10 * phi + np.array(p.ripple_phase)) + 0.05 * np.sin(20 * phi + np.array(p.ripple_phase2))
    np.testing.assert_allclose(_ripple(BallbotModel(p), phi), expected, rtol=0, atol=1e-15)
    # the torque acts like a motor torque: the accelerations with tau = -ripple are those of no torque
    m, R, w = BallbotModel(p), np.eye(3), np.array([0.1, -0.2, 0.3])
    a = m.accelerations(R, w, 0.5 * w, tau=-expected, phi=phi)
    b = BallbotModel(BallbotParams()).accelerations(R, w, 0.5 * w, tau=np.zeros(3), phi=phi)
    np.testing.assert_allclose(np.concatenate(a), np.concatenate(b), rtol=0, atol=1e-13)


def test_by_default_there_is_no_ripple_whatever_the_wheel_angles():
    m = BallbotModel(BallbotParams())
    assert np.all(_ripple(m, [0.3, 1.7, -4.0]) == 0.0)


def test_a_phase_vector_of_the_wrong_length_is_refused_naming_it():
    with pytest.raises(ValueError, match="parameter 'ripple_phase' must have one entry per wheel"):
        BallbotParams(ripple_phase=(0.1, 0.2)).validate()
    r_hat, u_hat = BallbotParams().wheels()
    with pytest.raises(ValueError, match="'ripple_phase2' has 3 entries but the robot has 4 wheels"):
        from plant import omni_wheel_layout

        BallbotModel(BallbotParams(ripple_phase2=(0.1, 0.2, 0.3)), *omni_wheel_layout(math.pi / 4, 4))
    assert BallbotParams().for_wheels(4).ripple_phase == (0.0,) * 4  # the default resizes


@pytest.mark.parametrize(
    "change, message",
    [
        ({"switches": 0.0}, "parameter 'switches' must be > 0"),
        ({"harmonics": 3}, "parameter 'harmonics' must be 1 or 2"),
        ({"harmonics": 1.5}, "parameter 'harmonics' must be an integer"),
        ({"span": 0}, "parameter 'span' must be an integer in"),
        ({"amplitude_prior": -1.0}, "parameter 'amplitude_prior' must be > 0"),
        ({"memory": math.inf}, "parameter 'memory' must be finite"),
        ({"highpass": 0.0}, "parameter 'highpass' must be > 0"),
        ({"residual_noise": 0.0}, "parameter 'residual_noise' must be > 0"),
        ({"tau_max": -3.0}, "parameter 'tau_max' must be >= 0"),
    ],
)
def test_bad_canceller_parameters_are_refused_naming_them(change, message):
    with pytest.raises(ValueError, match=message):
        RippleCanceller(RippleParams(**{**RippleParams().__dict__, **change}))


def test_the_canceller_refuses_bad_inputs_naming_them():
    c = RippleCanceller()
    good = dict(tau_cmd=np.zeros(3), enc=np.zeros(3), gyro=np.zeros(3), R_b=np.eye(3), omega_b=np.zeros(3))
    with pytest.raises(ValueError, match="input 'enc' of the ripple canceller is not finite"):
        c.update(**{**good, "enc": [0.0, math.nan, 0.0]}, h=1e-3)
    with pytest.raises(ValueError, match="input 'R_b' is not a rotation"):
        c.update(**{**good, "R_b": 2 * np.eye(3)}, h=1e-3)
    with pytest.raises(ValueError, match="input 'tau_cmd' of the ripple canceller needs 3 values"):
        c.update(**{**good, "tau_cmd": np.zeros(4)}, h=1e-3)
    np.testing.assert_array_equal(c.update(**good, h=1e-3), np.zeros(3))  # no history yet: the command


def test_on_a_spinning_ball_with_known_model_the_estimate_is_the_ripple_within_a_fifth_of_a_second():
    """The sphere's equation holds exactly on the plant: with the model known, the estimates of a
    ripple with its own phase per wheel come within 1 % in 0.2 s of open-loop torques."""
    plant = BallbotPlant(
        BallbotParams(ripple_amplitude=AMPLITUDE, ripple_phase=tuple(PHASE)),
        initial=InitialState(omega_s0=(3.0, -2.0, 1.0)),
    )
    c = RippleCanceller(RippleParams(cancel=False, threshold=0.0))  # the estimate itself, not its significant part
    for k in range(200):
        y = OUTPUTS.split(plant.y)
        tau = c.update(
            0.5 * np.sin(np.array([3.0, 5.0, 7.0]) * k * 1e-3), y["enc"], y["gyro"], y["R_b"], y["omega_b"], 1e-3
        )
        plant.advance(1e-3, tau)
    est = ripple_outputs().split(c.y)
    err = np.abs(est["ripple_amplitude"] * np.exp(1j * est["ripple_phase"]) - AMPLITUDE * np.exp(1j * PHASE))
    assert err.max() < 0.01 * AMPLITUDE


def _phasor_error(result):
    """Relative error |A_hat e^(i psi_hat) - A e^(i psi)| / A per sample and wheel."""
    A = np.column_stack([result.data[f"canc.ripple_amplitude[{j}]"] for j in (1, 2, 3)])
    psi = np.column_stack([result.data[f"canc.ripple_phase[{j}]"] for j in (1, 2, 3)])
    return np.abs(A * np.exp(1j * psi) - AMPLITUDE * np.exp(1j * PHASE)) / AMPLITUDE


def test_on_the_circle_the_amplitude_and_phase_estimates_reach_5_percent_within_2_s_and_stay(scenario_result):
    r = scenario_result("circle-ripple")
    err = _phasor_error(r)
    assert err[r.t >= 2.0].max() < 0.05  # both the amplitude (5 %) and the phase (0.05 rad)
    assert err[0].min() > 0.9  # it starts from nothing


def test_the_canceller_subtracts_its_estimate_at_the_next_wheel_angle_and_that_is_the_plants_ripple(
    scenario_result,
):
    """On circle-ripple's recorded outputs, by formulations other than the kernel's: the torque is
    the command less the subtracted ripple, exactly; the subtracted ripple is the polar form of
    the published estimate, A sin(n phi + psi), at the wheel angle extrapolated half a sample,
    phi = enc_k + (enc_k - enc_k-1) / 2 (the kernel sums a sin + b cos); and from 2 s on it is the
    plant's own ripple (1.5 N.m, its phases, n = 10) at the true wheel angle in the middle of the
    next sample, (enc_k + enc_k+1) / 2, within 5 % of its amplitude."""
    r = scenario_result("circle-ripple")
    wheels = lambda name: np.column_stack([r.data[f"{name}[{j}]"] for j in (1, 2, 3)])  # noqa: E731
    cmd, tau, ripple, enc = wheels("ctrl.tau"), wheels("canc.tau"), wheels("canc.tau_ripple"), wheels("plant.enc")
    A, psi = wheels("canc.ripple_amplitude"), wheels("canc.ripple_phase")
    assert np.abs(tau - (cmd - ripple)).max() < 1e-12
    phi = enc[1:] + 0.5 * (enc[1:] - enc[:-1])
    assert np.abs(A[1:] * np.sin(10.0 * phi + psi[1:]) - ripple[1:]).max() < 1e-9
    truth = AMPLITUDE * np.sin(10.0 * 0.5 * (enc[:-1] + enc[1:]) + PHASE)
    after = r.t[:-1] >= 2.0
    assert np.abs(ripple[:-1] - truth)[after].max() < 0.05 * AMPLITUDE
    assert np.abs(ripple[:-1]).max() > 0.9 * AMPLITUDE  # a ripple was subtracted


@pytest.mark.parametrize("scenario", ["circle-ripple", "station-smc-s2-ripple", "linear-robot-like-ripple"])
def test_on_a_plant_without_ripple_the_canceller_is_harmless(scenario, scenario_result):
    """must show 4: the estimates stay below 1 % of 0.3 N.m and the metrics equal those without it
    (the canceller estimating only, tau = cmd.tau) to 1 %."""
    on = scenario_result(scenario, {"plant.ripple_amplitude": 0.0})
    off = scenario_result(scenario, {"plant.ripple_amplitude": 0.0, "canc.cancel": False})
    assert max(on.data[f"canc.ripple_amplitude[{j}]"].max() for j in (1, 2, 3)) < 0.003
    for name, value in evaluate(off)[0].items():
        assert evaluate(on)[0][name] == pytest.approx(value, rel=0.01, abs=1e-9), name


def test_without_cancelling_the_gyro_peaks_at_each_wheels_ripple_frequency_as_the_speeds_change(scenario_result):
    """must show 1: the spectrogram of the gyro peaks within 2 % of n |phi_j'| / 2 pi on every frame
    where wheel j's line is resolvable: above 5 Hz, 3 bins from the other wheels' and sweeping by less
    than 20 % over the frame."""
    r = scenario_result("circle-ripple", {"canc.cancel": False})
    gyro = np.column_stack([r.data[f"plant.gyro[{i}]"] for i in (1, 2, 3)])
    enc = np.column_stack([r.data[f"plant.enc[{i}]"] for i in (1, 2, 3)])
    window = 0.25
    centres, freqs, power = spectrogram(r.t, gyro, window)
    f = wheel_frequencies(r.t, enc, 10.0)
    idx = np.searchsorted(r.t, centres)
    half = int(round(window / 2 / (r.t[1] - r.t[0])))
    expected = f[idx]
    sweep = np.array([np.ptp(f[max(0, i - half) : i + half], axis=0) for i in idx]) / np.maximum(expected, 1e-9)
    others = np.array([[np.min(np.abs(np.delete(row, j) - row[j])) for j in range(3)] for row in expected])
    ok = (expected >= 5.0) & (others >= 3 / window) & (sweep < 0.2)
    peaks = peak_frequencies(freqs, power, expected)
    rel = np.abs(peaks - expected)[ok] / expected[ok]
    assert ok.sum() > 100 and np.ptp(expected[ok]) > 20.0  # many frames, over a wide range of frequencies
    assert rel.max() < 0.02, (rel.max(), ok.sum())


def test_the_ripple_power_of_a_sinusoid_at_a_wheels_frequency_is_half_its_amplitude_squared():
    """scenarios.format.metrics.ripple_power: a gyro that oscillates with amplitude a at the ripple
    frequency of a wheel turning at a changing speed has power a^2 / 2 there; what oscillates
    elsewhere is not counted."""
    from scenarios.format.metrics import ripple_power

    t = np.arange(0.0, 5.0, 1e-3)
    phi = 2.0 * t + 0.3 * t**2  # rad: 3.2 to 6.2 Hz at n = 10
    gyro = 0.02 * np.sin(10.0 * phi) + 0.05 * np.sin(2 * np.pi * 60.0 * t)  # the ripple and a 60 Hz line
    data = {"g[1]": gyro, "g[2]": 0 * t, "g[3]": 0 * t, "e[1]": phi}
    value = ripple_power(data, t, ["g[1]", "g[2]", "g[3]"], ["e[1]"], 10.0)
    assert value == pytest.approx(10 * math.log10(0.02**2 / 2), abs=0.7)  # 15 %: a frame sees the chirp move


def test_cancelling_lowers_the_gyro_power_at_the_ripple_frequencies_by_20_db_in_the_robot_like_pipeline(
    scenario_result,
):
    """must show 2, its spectral part, on linear-robot-like-ripple."""
    on = evaluate(scenario_result("linear-robot-like-ripple"))[0]["gyro_ripple_power"]
    off = evaluate(scenario_result("linear-robot-like-ripple", {"canc.cancel": False}))[0]["gyro_ripple_power"]
    assert off - on >= 20.0, (off, on)


def test_a_wheel_held_at_rest_is_cancelled_from_its_first_windows(scenario_result):
    """station-smc-s2-ripple starts upright at rest: each wheel is held against its ripple's present
    value A sin(n phi_j + psi_j), which the first windows show although the wheels turn through
    far less than a ripple period; the canceller subtracts it within 0.1 s, to 1 %."""
    r = scenario_result("station-smc-s2-ripple")
    d, t = r.data, r.t
    enc = np.column_stack([d[f"plant.enc[{j}]"] for j in (1, 2, 3)])
    est = np.column_stack([d[f"canc.tau_ripple[{j}]"] for j in (1, 2, 3)])
    early = (t >= 0.1) & (t <= 0.9)  # before the push at 1 s
    assert np.ptp(enc[t <= 0.9], axis=0).max() < 0.02  # rad: a twentieth of a period (2 pi / n)
    truth = AMPLITUDE * np.sin(10.0 * enc + PHASE)
    assert np.abs(est - truth)[early].max() < 0.01 * AMPLITUDE
    assert np.abs(est[t < 0.0035]).max() == 0.0  # from nothing: no window (2 span + 1 readings) yet


def test_in_station_keeping_cancelling_brings_the_effort_within_20_percent_of_no_ripple(scenario_result):
    """must show 2, its effort part, on station-smc-s2-ripple (the perfect observer: no estimate
    error to compare)."""
    on = evaluate(scenario_result("station-smc-s2-ripple"))[0]["effort"]
    off = evaluate(scenario_result("station-smc-s2-ripple", {"canc.cancel": False}))[0]["effort"]
    free = evaluate(scenario_result("station-smc-s2-ripple", {"plant.ripple_amplitude": 0.0}))[0]["effort"]
    assert on <= 1.2 * free < 0.1 * off, (on, free, off)


def test_in_the_robot_like_pipeline_the_position_estimate_error_is_within_20_percent_of_no_ripple(scenario_result):
    """must show 2, its estimate part, on linear-robot-like-ripple (one seeded noisy run)."""
    name = "position_estimate_error_final"
    on = evaluate(scenario_result("linear-robot-like-ripple"))[0][name]
    free = evaluate(scenario_result("linear-robot-like-ripple", {"plant.ripple_amplitude": 0.0}))[0][name]
    assert abs(on - free) <= 0.2 * free, (on, free)


def test_the_spectrogram_figure_draws_the_gyro_and_each_wheels_expected_frequency(scenario_result):
    from scenarios.outputs.results import figure_panels

    r = scenario_result("circle-ripple", {"canc.cancel": False})
    spec = next(f for f in r.scenario.figures if "spectrogram" in f)
    (panel,) = figure_panels(r, spec)
    centres, freqs, z, label = panel.image
    assert z.shape == (len(centres), len(freqs)) and np.all(np.isfinite(z)) and freqs.max() <= spec["f_max"]
    assert [c.label for c in panel.curves] == [f"n |plant.enc[{j}]'| / 2 pi" for j in (1, 2, 3)]
    assert "dB" in label


def test_a_spectrogram_figure_without_its_wheel_angles_or_with_a_bad_number_is_refused_at_load(tmp_path, fmu_dir):
    from scenarios.format.scenario import ScenarioError, load_scenario
    from scenarios.outputs.doctables import SCENARIO_DIR

    text = (SCENARIO_DIR / "circle-ripple.toml").read_text()
    for bad, says in (
        (text.replace("f_max = 80.0", "f_max = -1.0"), "(got f_max = -1.0)"),
        (text.replace('angles = "plant.enc"\n', ""), "a spectrogram needs angles"),
    ):
        path = tmp_path / "case.toml"
        path.write_text(bad)
        with pytest.raises(ScenarioError, match=r"case\.toml:\d+: \[figures\[0\]\]") as err:
            load_scenario(path, fmu_dir)
        assert says in str(err.value)
