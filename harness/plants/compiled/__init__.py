"""Compiled twins of the plants' per-step Python (harness/plants/compiled/motorcycle.py)."""
