"""One-time warnings of the library objects (a saturated torque, a fallen body, a sensor fallback).

A condition that persists for thousands of samples is reported once per run: to the FMU's log
when the adapter passes its logger, otherwise to :mod:`logging`; never silently dropped.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

__all__ = ["WarnsOnce"]


class WarnsOnce:
    """Mixin of the library objects that warn: :meth:`warn_once` sends each kind of warning once.

    The kinds already sent (``warned``) are part of the object's state, saved and restored with
    it; the sink (``_warn``) is not: an FMU adapter rebinds it to its own log after a restore.
    """

    warned: set[str]
    _warn: Callable[[str], object] | None

    def init_warnings(self, warn: Callable[[str], object] | None, logger: str) -> None:
        """Send warnings to ``warn``, or to ``logging.getLogger(logger)`` when it is None."""
        self._warn = warn or logging.getLogger(logger).warning
        self.warned = set()

    def warn_once(self, key: str, message: str) -> bool:
        """Send ``message`` unless a warning of kind ``key`` was sent; True when sent now."""
        if key in self.warned:
            return False
        self.warned.add(key)
        if self._warn is not None:
            self._warn(message)
        return True
