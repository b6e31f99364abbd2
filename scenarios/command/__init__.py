"""The ``ballbot`` command: entry installs the signal handlers and starts it; cli parses and runs the subcommands."""
