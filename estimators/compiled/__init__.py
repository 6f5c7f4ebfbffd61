"""Compiled (numba) twins of the estimators; the pure-Python ones stay the reference."""
