"""Experiment drivers behind ``ca-river experiment``, ``stability`` and ``bench``: each
runs a set of scenes and turns their run folders into tables and figures."""
