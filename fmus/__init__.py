"""The FMUs: native C FMUs, FMI 2.0 and 3.0 (fmus/native), and pythonfmu adapters (FMI 2.0) over the Python laws.

The native FMUs are thin model parts over the C kernels (the plants, the geometric controllers and
observer, the trajectory controller, the ripple canceller, the perfect observer, the reference and
disturbance sources); the pythonfmu FMUs wrap the library objects whose law is Python (the LQR, the
Kalman filter, the EKF, the adaptive controller).

``python -m fmus.build`` (or ``ballbot build``) packages every FMU into ``build/fmus/``.
"""
