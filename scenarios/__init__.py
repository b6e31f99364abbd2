"""Co-simulation master, scenario files, sweeps, tuning and the ``ballbot`` command.

The Python API (scenarios.api): ``scenarios.run``, ``scenarios.load``, ``scenarios.sweep``,
``scenarios.tune`` and their results. Loaded on first use, so that ``import scenarios`` (and the
command's start-up, scenarios.command.entry) stays light.
"""

import importlib

__all__ = ["run", "load", "sweep", "load_sweep_spec", "tune", "Result", "SweepResult", "default_fmus"]


def __getattr__(name):
    if name == "tune":
        from .studies.tuning import tune

        return tune
    if name in __all__:
        from . import api

        return getattr(api, name)
    try:  # a submodule: scenarios.api, scenarios.engine.master ...
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":  # the submodule exists and misses a package of its own
            raise
        raise AttributeError(f"module 'scenarios' has no attribute '{name}'") from None
