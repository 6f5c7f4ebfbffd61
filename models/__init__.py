"""The seed's vehicle models as pure numpy functions (no MuJoCo, no I/O).

Importing the package first sets numba's optimization level and cache folder
(models/numba_env.py), before any of its modules imports numba."""

from unimoto.models.numba_env import choose_cache_dir

choose_cache_dir()
