"""Compiled (numba) twins of the controllers; the pure-Python ones stay the reference."""
