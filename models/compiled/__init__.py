"""Compiled (numba) twins of the models' pure functions, and what every kernel shares."""
