"""Entry point of the ``ballbot`` command: a signal ends it quietly with 128 + its number.

The handlers are installed when this module is imported, before anything heavy loads. While
the command's modules load they only note the signal (a handler that raised could be swallowed
by an extension module's import); once loaded, a noted signal ends the command before it does
anything, and later ones raise :class:`Interrupted`, which ends it with a one-line message. Such
a signal is also noted in scenarios.engine.master.STOP, so that one a library wraps into an error of its
own (ctypes turns an exception during argument conversion into ``ArgumentError``) still ends the
command as a signal. During a run the master's handlers take over (scenarios.engine.master.request_stop).
"""

import signal
import sys

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: signals that arrived while the command was starting, in order
PENDING = []


class Interrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP outside a run; ``args[0]`` is the signal number (a BaseException,
    like KeyboardInterrupt, so that no ``except Exception`` takes it for an error)."""


def _note(signum, frame):
    PENDING.append(signum)


for _s in SIGNALS:
    signal.signal(_s, _note)


def main():
    from fmpy import model_description  # noqa: F401  (loads lxml now: validation imports it)

    from scenarios.command.cli import main as cli_main
    from scenarios.engine.master import request_stop

    if PENDING:
        return 128 + PENDING[0]

    def _raise(signum, frame):
        request_stop(signum)
        raise Interrupted(signum)

    try:
        for s in SIGNALS:
            signal.signal(s, _raise)
        return cli_main()
    except Interrupted as e:
        print(f"interrupted ({signal.Signals(e.args[0]).name})", file=sys.stderr)
        return 128 + e.args[0]
