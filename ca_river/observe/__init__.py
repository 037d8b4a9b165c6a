"""Observables: what is read off a lattice state or a run's time series (the footprint,
the river and its azimuth, stop-up fronts, regimes, the Hele-Shaw foot, topography)."""
