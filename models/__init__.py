"""The seed's vehicle models as pure numpy functions (no MuJoCo, no I/O)."""
