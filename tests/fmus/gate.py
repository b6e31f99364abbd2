"""Test FMU: a gate that can hold a run at its first step until it is released, so that a test
can act while a run is certainly in progress (a kill, a timeout) without racing the clock.

Without the environment variable ``BALLBOT_TEST_GATE`` it does nothing: a scenario with a gate
runs as it would without one (the gate has no inputs, and its one output nobody reads). With
``BALLBOT_TEST_GATE = FOLDER``, each run counts itself at its first step (a line appended to
``FOLDER/runs``); the run whose count is ``BALLBOT_TEST_GATE_AT`` (every run if unset) writes
``FOLDER/held-N-PID`` (N its count, PID its process) and then waits for a line on the FIFO ``FOLDER/release``: it
cannot go on until a test writes there (or kills it). The counter is a file, so it counts the
runs of every process that shares the folder (sweep workers, a study's trials).
"""

import os
from pathlib import Path

from pythonfmu import Fmi2Causality

from fmus._slave import Slave


class Gate(Slave):
    """Holds the run whose count is BALLBOT_TEST_GATE_AT at its first step (test component)."""

    description = "Holds a run until released (test component)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._held = self.real("held", Fmi2Causality.output, "1", "1 once this run was held and released")
        self._first = True

    def initialize(self):
        self._first = True

    def step(self, current_time, step_size):
        folder = os.environ.get("BALLBOT_TEST_GATE")
        if self._first and folder:
            n, at = self._count(Path(folder)), int(os.environ.get("BALLBOT_TEST_GATE_AT", "0"))
            if at in (0, n):
                self._hold(Path(folder), n)
        self._first = False

    @staticmethod
    def _count(folder):
        """This run's number in the folder (1, 2, ...: exact when the runs are sequential)."""
        fd = os.open(folder / "runs", os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        try:
            os.write(fd, b"run\n")  # one write(2) with O_APPEND: no line lost between processes
        finally:
            os.close(fd)
        return len((folder / "runs").read_bytes().splitlines())

    def _hold(self, folder, n):
        try:
            os.mkfifo(folder / "release")
        except FileExistsError:
            pass
        (folder / f"held-{n}-{os.getpid()}").write_text(f"{os.getpid()}\n")
        with open(folder / "release") as fifo:  # blocks until a writer opens it, then until its line
            fifo.readline()
        self._vals[self._held] = 1.0
