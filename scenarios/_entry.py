"""Entry point of the ``ballbot`` command: Ctrl-C while the modules load ends it quietly (130)."""
import signal
import sys


def main():
    signal.signal(signal.SIGINT, lambda signum, frame: sys.exit(128 + signum))
    from .cli import main as cli_main
    return cli_main()
