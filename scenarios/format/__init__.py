"""The scenario format: loading and validating scenario files, metrics and expectations, a signal's spectrum."""
