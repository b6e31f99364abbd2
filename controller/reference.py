r"""Position references for the shape-space planner (section 5-5) and the trajectory planner
(docs/trajectory.md): set point, circle, segments, figure-eight.

Each gives the desired ball position, velocity and acceleration (m, m/s, m/s^2, inertial x-y).

- set point: :math:`p_d` constant;
- circle (5-78): :math:`p = c_0 + a[\sin(ct), \cos(ct)]`, :math:`v = ac[\cos(ct), -\sin(ct)]`,
  :math:`\dot v = -ac^2[\sin(ct), \cos(ct)]`;
- segments (5-5-6, errata form): between vertices :math:`p_i \to p_j` in :math:`t_\delta`,
  :math:`p = p_i + (p_j - p_i)\,\tfrac12\,(1 - \cos(\pi\tau/t_\delta))`, cycling through the
  vertices (after the last comes the first);
- figure-eight (a lemniscate of Gerono through the centre, docs/trajectory.md):
  :math:`p = c_0 + a[\sin(ct), \tfrac12\sin(2ct)]`, :math:`v = ac[\cos(ct), \cos(2ct)]`,
  :math:`\dot v = -ac^2[\sin(ct), 2\sin(2ct)]`.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, replace
from functools import lru_cache

from plant.params import check_finite, check_one_of, dataclass_from_values, param
from plant.signals import Layout, Signal

from ._core import REF_MAX_VERTICES, CReference, lib

__all__ = ["Reference", "REFERENCE", "KINDS", "MAX_VERTICES"]

KINDS = ("setpoint", "circle", "segments", "figure8")
#: the position reference a controller reads (the outputs of :meth:`Reference.value`, inertial x-y)
REFERENCE = Layout(
    Signal("p_ref", (2,), "m", "reference position"),
    Signal("v_ref", (2,), "m/s", "reference velocity"),
    Signal("a_ref", (2,), "m/s2", "reference acceleration"),
)
MAX_VERTICES = REF_MAX_VERTICES


@dataclass(frozen=True)
class Reference:
    """Parameters of a position reference (see module docstring)."""

    kind: str = param("setpoint", "-", "setpoint, circle, segments or figure8")
    p_d: tuple = param((0.0, 0.0), "m", "set point (x, y)")
    center: tuple = param((0.0, 0.0), "m", "centre of the circle or figure-eight")
    radius: float = param(2.0, "m", "radius a of the circle (5-78), half-width of the figure-eight")
    rate: float = param(2 * math.pi / 5, "rad/s", "angular frequency c of the circle (5-78) and figure-eight")
    vertices: tuple = param(((0.0, 0.0), (3.0, 1.5), (0.0, 3.0)), "m", "vertices of the segments")
    t_delta: float = param(3.0, "s", "time between two vertices")

    @classmethod
    def from_parameters(cls, values) -> Reference:
        """The reference of flat parameter values: the first ``n_vertices`` rows of the vertex
        table ``vertices[i,1..2]`` (m), every other field by name (the ReferenceGenerator FMU's
        variables)."""
        n = values["n_vertices"]
        if not 2 <= n <= MAX_VERTICES:
            raise ValueError(f"parameter 'n_vertices' must be 2..{MAX_VERTICES}, got {n!r}")
        vertices = tuple(
            (float(values[f"vertices[{i},1]"]), float(values[f"vertices[{i},2]"])) for i in range(1, n + 1)
        )
        return replace(dataclass_from_values(cls, values), vertices=vertices)

    def validate(self) -> Reference:
        """Raise ``ValueError`` naming the first invalid parameter; return ``self``."""
        check_one_of(self, "kind", KINDS)
        check_finite(self)
        if self.kind in ("circle", "figure8") and not self.radius > 0:
            raise ValueError(f"parameter 'radius' must be > 0, got {self.radius!r}")
        if self.kind == "segments":
            if not 2 <= len(self.vertices) <= MAX_VERTICES:
                raise ValueError(f"parameter 'vertices' needs 2 to {MAX_VERTICES} points, got {len(self.vertices)}")
            if not self.t_delta > 0:
                raise ValueError(f"parameter 't_delta' must be > 0, got {self.t_delta!r}")
        return self

    def value(self, t) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Return ``(p, v, a)``, each a 2-tuple, at time ``t`` (s): the C kernel
        (controller/csrc/reference.c, the same in the ReferenceGenerator FMU)."""
        out = (ctypes.c_double * 6)()
        lib.bb_reference_value(ctypes.byref(_c_struct(self)), float(t), out)
        return (out[0], out[1]), (out[2], out[3]), (out[4], out[5])


@lru_cache(maxsize=256)
def _c_struct(params: Reference) -> CReference:
    """The validated reference as the C kernel's ``bb_reference``."""
    params.validate()
    flat = [x for xy in params.vertices for x in xy]
    return CReference(
        kind=KINDS.index(params.kind),
        n_vertices=len(params.vertices),
        p_d=tuple(params.p_d),
        center=tuple(params.center),
        radius=params.radius,
        rate=params.rate,
        vertices=tuple(flat),
        t_delta=params.t_delta,
    )
