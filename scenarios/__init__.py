"""Co-simulation master, scenario files and the ``ballbot`` command."""
