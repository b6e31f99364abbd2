"""The run engine: the co-simulation master on fmpy, FMU loading and checks, and the C stepping loop (csrc/)."""
