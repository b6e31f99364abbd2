r"""Switching functions of the sliding-mode laws (section 5-3-2), the C kernel's.

.. math::
    \operatorname{sgn}(s) = \begin{cases} 1 & s > 0 \\ 0 & s = 0 \\ -1 & s < 0 \end{cases}, \qquad
    \operatorname{sat}(s, \Delta) = \begin{cases} s/\Delta & |s| \le \Delta \\
    \operatorname{sgn}(s) & |s| > \Delta \end{cases}

(standard signs: (5-41) prints sgn inverted, see the errata; sat is (5-58)).
"""

import numpy as np

from ._core import lib

__all__ = ["sgn", "sat"]


def sgn(x) -> np.ndarray:
    """Standard sign of each element of ``x``: +1 for x > 0, 0 at 0, -1 for x < 0."""
    return np.array([lib.bb_sgn(float(v)) for v in np.ravel(x)])


def sat(x, delta) -> np.ndarray:
    """Boundary-layer saturation of each element of ``x``: x/delta inside |x| <= delta, sgn(x)
    outside (5-58)."""
    return np.array([lib.bb_sat(float(v), float(delta)) for v in np.ravel(x)])
