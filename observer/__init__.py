"""Geometric observers and the Kalman filter (thesis chapters 6 and 7)."""
