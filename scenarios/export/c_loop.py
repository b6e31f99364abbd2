"""A scenario as a job for the plain C master of docs/examples/run_loop.c (a host without Python).

The job lists the components in the scenario's stepping order (run_loop steps them Gauss–Seidel,
as our master does by default), their parameter and constant input values by value reference,
the connections and the recorded signals. Only single-rate scenarios of FMI 2 FMUs fit: the C
master has no periods, stop conditions or metrics.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from fmpy import read_model_description

from scenarios.engine.fmu import extracted_dir

__all__ = ["loop_job"]

_TYPES = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}


def _text(value, kind):
    if kind == "B":
        return "true" if value else "false"
    return repr(float(value)) if kind == "R" else str(value)


def loop_job(sc, record, path: Callable[[Path], str] = str) -> str:
    """The job text of scenario ``sc`` recording ``record`` (``(component, variable)`` pairs);
    ``path`` turns an unzipped FMU folder into the host's spelling of it (``Z:\\...`` under wine).
    Raises ``ValueError`` naming what the C master cannot run (a multirate component)."""
    lines = []
    for name, comp in sc.components.items():
        if comp.period_steps != 1:
            raise ValueError(f"component '{name}' runs every {comp.period_steps} steps: run_loop is single-rate")
        md = read_model_description(str(comp.fmu))
        lines.append(f"fmu {name} {path(extracted_dir(comp.fmu))} {md.coSimulation.modelIdentifier} {md.guid}")
        for var, value in {**comp.parameters, **comp.inputs}.items():
            v = comp.variables[var]
            kind = _TYPES[v.type]
            lines.append(f"set {name} {kind} {v.valueReference} {_text(value, kind)}")
    for src, svar, dst, dvar in sc.connections:
        s, d = sc.components[src].variables[svar], sc.components[dst].variables[dvar]
        lines.append(f"connect {src} {s.valueReference} {dst} {d.valueReference}")
    lines += [f"record {c} {sc.components[c].variables[v].valueReference}" for c, v in record]
    return "\n".join(lines) + "\n"
