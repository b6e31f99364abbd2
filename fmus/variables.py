"""The FMU variable tables both FMU builders use: units and variable declarations.

A floor below the two builders (the pythonfmu base :mod:`fmus._slave` and the native builder
:mod:`fmus.native.build`): the SI exponents of every unit the project writes, and :class:`Var`,
one scalar variable of a model description, declared from the library's parameter dataclasses
(:func:`dataclass_vars`) and signal layouts (:func:`signal_vars`), whose field metadata carry
unit and description, so that no FMU restates them.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

__all__ = ["UNITS", "Var", "dataclass_vars", "signal_vars", "number_offsets", "signal_start"]

#: SI base-unit exponents of every unit the project uses (FMI UnitDefinitions)
UNITS = {
    "1": {},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad2": {"rad": 2},
    "rad2/s2": {"rad": 2, "s": -2},
    "rad2/s3": {"rad": 2, "s": -3},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "W": {"kg": 1, "m": 2, "s": -3},
    "m.s": {"m": 1, "s": 1},
    "1/m2": {"m": -2},
    "1/rad2": {"rad": -2},
    "s2/m2": {"s": 2, "m": -2},
    "s2/rad2": {"s": 2, "rad": -2},
    "1/(m.s)2": {"m": -2, "s": -2},
    "1/(N.m)2": {"kg": -2, "m": -4, "s": 4},
}


@dataclass
class Var:
    """One scalar variable (FMI 2 granularity); FMI 3 groups ``name[i]`` / ``name[i,j]`` into arrays.

    ``causality``: parameter, calculatedParameter, input, output or local; ``unit`` None for
    Boolean, Integer and String variables; ``offset``: its slot in the native FMU's storage."""

    name: str
    type: str  # Real, Integer, Boolean, String
    causality: str
    unit: str | None
    description: str
    start: object = None
    offset: int = 0

    def __post_init__(self):
        if self.unit is not None and self.unit not in UNITS:
            raise ValueError(f"unit '{self.unit}' of '{self.name}' has no UnitDefinition")

    @property
    def base(self) -> str:
        return self.name.split("[")[0]

    @property
    def index(self) -> tuple[int, ...]:
        m = re.search(r"\[([\d,]+)\]$", self.name)
        return tuple(int(i) for i in m.group(1).split(",")) if m else ()


def dataclass_vars(instance, exclude=(), causality="parameter") -> list[Var]:
    """One parameter per field of a parameter dataclass, with its default as start value:
    Boolean for a bool, String for a str, Integer for an int, ``name[i]`` Reals for a tuple,
    else a Real (fields in ``exclude`` left out)."""
    out = []
    for f in dataclasses.fields(instance):
        if f.name in exclude:
            continue
        v, unit, doc = getattr(instance, f.name), f.metadata["unit"], f.metadata["doc"]
        if isinstance(v, bool):
            out.append(Var(f.name, "Boolean", causality, None, doc, v))
        elif isinstance(v, str):
            out.append(Var(f.name, "String", causality, None, doc, v))
        elif isinstance(v, tuple):
            out += [
                Var(f"{f.name}[{i + 1}]", "Real", causality, unit, f"{doc} ({i + 1})", float(x))
                for i, x in enumerate(v)
            ]
        elif isinstance(v, int):
            out.append(Var(f.name, "Integer", causality, None, doc, v))
        else:
            out.append(Var(f.name, "Real", causality, unit, doc, float(v)))
    return out


def signal_start(name: str) -> float:
    """Start value of a signal scalar: 1 on the diagonal of a rotation matrix ``R_*[i,i]`` (a zero
    matrix is no attitude), else 0."""
    base, _, idx = name.rpartition(".")[2].partition("[")
    ij = idx.rstrip("]").split(",")
    return 1.0 if base.startswith("R_") and len(ij) == 2 and ij[0] == ij[1] else 0.0


def signal_vars(layout, causality, prefix="") -> list[Var]:
    """The Real variables of a :class:`plant.signals.Layout`, in its order (``prefix`` before each
    name: ``true.`` for the PerfectObserver's inputs)."""
    return [Var(prefix + n, "Real", causality, u, d, signal_start(n)) for n, u, d in layout.scalars()]


def number_offsets(vs: list[Var]) -> list[Var]:
    """Give each variable its storage slot (numbers and strings counted apart); returns ``vs``."""
    n_num = n_str = 0
    for v in vs:
        if v.type == "String":
            v.offset, n_str = n_str, n_str + 1
        else:
            v.offset, n_num = n_num, n_num + 1
    return vs
