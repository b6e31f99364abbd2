"""Observers: geometric (chapter 6), the Kalman filter (chapter 7) and the error-state EKF (8-1), TRIAD attitude."""
