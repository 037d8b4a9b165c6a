"""ca_river: a Taichi cellular-automaton sandpile simulator for revolving rivers."""

__version__ = "0.1.0"
