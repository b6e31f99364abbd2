"""A scenario for other hosts: the SSP package (ssp) and the plain C master's job file (c_loop)."""
