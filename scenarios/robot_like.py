"""Which of the robot's imperfections break the linear pipeline's balance (thesis section 7-3)?

Runs ``linear-robot-like`` with each imperfection alone, all together, and stronger versions,
and writes a Markdown table. Usage: ``python -m scenarios.robot_like [--fmus build/fmus]
[--out results]``.
"""
from __future__ import annotations

import argparse
import copy
import math
from pathlib import Path

from .master import run
from .results import evaluate
from .scenario import SCENARIO_DIR, load_scenario

CLEAN = {"gyro_bias[1]": 0.0, "gyro_bias[2]": 0.0, "gyro_bias[3]": 0.0, "tau_max": 0.0,
         "ripple_amplitude": 0.0, "enc_quantum": 0.0}
BIAS = {"gyro_bias[1]": 0.0175, "gyro_bias[2]": -0.0122, "gyro_bias[3]": 0.0087}   # (1, -0.7, 0.5) dps
HARSH = {**BIAS, "enc_quantum": 2 * math.pi / 2048, "tau_max": 1.0, "ripple_amplitude": 1.5}
#: name -> (plant overrides, LQR delay, Kalman first-sample bias removal[, period of filter and LQR])
VARIANTS = {
    "noise only": ({}, 0, False),
    "gyro bias, not removed": (BIAS, 0, False),
    "gyro bias, removed with the first sample": (BIAS, 0, True),
    "encoder quantisation (2048/rev)": ({"enc_quantum": 2 * math.pi / 2048}, 0, False),
    "one sample of delay": ({}, 1, False),
    "torque limit 3 N.m": ({"tau_max": 3.0}, 0, False),
    "ripple 0.3 N.m": ({"ripple_amplitude": 0.3}, 0, False),
    "all of the above (linear-robot-like)": ({**BIAS, "enc_quantum": 2 * math.pi / 2048, "tau_max": 3.0,
                                               "ripple_amplitude": 0.3}, 1, True),
    "ripple 1.5 N.m": ({"ripple_amplitude": 1.5}, 0, False),
    "gyro bias 5 dps, not removed": ({k: 5 * v for k, v in BIAS.items()}, 0, False),
    "all, with ripple 1.5 N.m and torque limit 1 N.m": (HARSH, 1, True),
    "fix: the same without the sample of delay": (HARSH, 0, True),
    "fix: the same with filter and LQR at 1 kHz": (HARSH, 1, True, 0.001),
    "fix: the same with a 3 N.m motor limit": ({**HARSH, "tau_max": 3.0}, 1, True),
    "fix: the same with single-row wheels (no ripple)": ({**HARSH, "ripple_amplitude": 0.0}, 1, True),
}


def study(fmu_dir, progress=True):
    """Run every variant; returns ``[(name, status, metrics)]``."""
    base = load_scenario(SCENARIO_DIR / "linear-robot-like.toml", fmu_dir)
    rows = []
    for name, (plant, delay, first_sample, *period) in VARIANTS.items():
        sc = copy.deepcopy(base)
        sc.name = f"robot-like: {name}"
        sc.components["plant"].parameters.update({**CLEAN, **plant})
        sc.components["ctrl"].parameters["delay"] = delay
        sc.components["obs"].parameters["bias_from_first_sample"] = first_sample
        for c in ("obs", "ctrl") if period else ():
            sc.components[c].parameters["period"] = period[0]
            sc.components[c].period_steps = int(round(period[0] / sc.step))
        res = run(sc)
        values, _ = evaluate(res)
        rows.append((name, res.status, values))
        if progress:
            print(f"  {name}: max tilt {values['max_tilt']:.2f} deg", flush=True)
    return rows


def table(rows):
    lines = ["| imperfection | balances | max tilt [deg] | final position [m] | position estimate error [m] | effort [N²m²s] |",
             "|---|---|---|---|---|---|"]
    for name, status, v in rows:
        ok = status != "error" and v["min_b3z"] > 0.5
        lines.append(f"| {name} | {'yes' if ok else '**no**'} | {v['max_tilt']:.2f} | {v['final_position']:.3f} "
                     f"| {v['position_estimate_error_final']:.3f} | {v['effort']:.3g} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmus", default="build/fmus")
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    text = table(study(args.fmus))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robot-like.md").write_text("# linear-robot-like: each imperfection alone and together\n\n" + text)
    print(text)


if __name__ == "__main__":
    main()
