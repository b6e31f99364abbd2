r"""Signal layouts: the one declaration of every flat array the components exchange.

A :class:`Layout` is an ordered list of named :class:`Signal` blocks (scalar, vector or 3 x 3
matrix) packed into one float array. From it come the FMU variables (:meth:`Layout.scalars`:
``name``, ``name[i]`` or ``name[i,j]``, row-major), the slices the library reads and writes
(:meth:`Layout.slice`, :meth:`Layout.split`, :meth:`Layout.pack`) and the tests' names, so no
component types an offset by hand. The C kernels' arrays (the plant state, its outputs, the
controller's inputs and outputs) are declared here in the C core's order; ``tests`` check each
layout against the values the C core writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Signal", "Layout"]


@dataclass(frozen=True)
class Signal:
    """One named block of a layout.

    Parameters
    ----------
    name : str
        Standard signal name (README, "Signals").
    shape : tuple of int
        ``()`` scalar, ``(n,)`` vector, ``(3, 3)`` rotation matrix (row-major).
    unit : str
        Unit of every element.
    doc : str
        Meaning, with its frame.
    """

    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str

    @property
    def size(self) -> int:
        """Number of scalars in the block."""
        return math.prod(self.shape)

    def scalars(self) -> list[tuple[str, str, str]]:
        """``(name, unit, doc)`` of each element, as FMU variables name them (1-based)."""
        if self.shape == ():
            return [(self.name, self.unit, self.doc)]
        if len(self.shape) == 1:
            return [(f"{self.name}[{i + 1}]", self.unit, f"{self.doc}, component {i + 1}") for i in range(self.size)]
        rows, cols = self.shape
        return [
            (f"{self.name}[{i + 1},{j + 1}]", self.unit, f"{self.doc}, row {i + 1} column {j + 1}")
            for i in range(rows)
            for j in range(cols)
        ]


class Layout:
    """An ordered set of :class:`Signal` blocks packed into one flat array.

    Parameters
    ----------
    *signals : Signal
        The blocks in array order; names must be unique.
    """

    def __init__(self, *signals: Signal):
        self.signals = tuple(signals)
        self._slices: dict[str, slice] = {}
        self._by_name: dict[str, Signal] = {}
        start = 0
        for s in self.signals:
            if s.name in self._slices:
                raise ValueError(f"signal '{s.name}' is declared twice in one layout")
            self._slices[s.name] = slice(start, start + s.size)
            self._by_name[s.name] = s
            start += s.size
        #: total number of scalars
        self.size = start
        self._index = {n: i for i, (n, _, _) in enumerate(self.scalars())}

    @property
    def names(self) -> tuple[str, ...]:
        """The blocks' names, in order."""
        return tuple(self._slices)

    def __contains__(self, name: str) -> bool:
        return name in self._slices

    def signal(self, name: str) -> Signal:
        """The block called ``name``."""
        return self._by_name[name]

    def slice(self, name: str) -> slice:
        """Where block ``name`` lies in the flat array."""
        return self._slices[name]

    def scalars(self) -> list[tuple[str, str, str]]:
        """``(name, unit, doc)`` of every scalar, in array order (the FMU variables)."""
        return [v for s in self.signals for v in s.scalars()]

    def index(self, scalar_name: str) -> int:
        """Position of one scalar (``"b3[3]"``, ``"R_b[1,2]"``, ``"energy"``) in the array."""
        return self._index[scalar_name]

    def select(self, *names: str) -> Layout:
        """A new layout of the named blocks, in the order given."""
        return Layout(*(self._by_name[n] for n in names))

    def split(self, flat) -> dict[str, np.ndarray]:
        """Views of ``flat`` (shape ``(size,)``) per block, each in its signal's shape."""
        flat = np.asarray(flat, dtype=float)
        if flat.shape != (self.size,):
            raise ValueError(f"a layout of {self.size} values got an array of shape {flat.shape}")
        return {s.name: flat[self._slices[s.name]].reshape(s.shape) for s in self.signals}

    def pack(self, out: np.ndarray | None = None, **values) -> np.ndarray:
        """Write each named block's values into ``out`` (a new zero array when ``None``)."""
        out = np.zeros(self.size) if out is None else out
        for name, v in values.items():
            out[self._slices[name]] = np.ravel(v)
        return out
