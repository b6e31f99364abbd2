"""FMI 2.0 co-simulation adapters (pythonfmu) over the plant, observer and controller objects.

``python -m fmus.build`` (or ``ballbot build``) packages every FMU into ``build/fmus/``.
"""
