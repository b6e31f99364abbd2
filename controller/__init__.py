"""Geometric and linear controllers (thesis chapters 5 and 7)."""
