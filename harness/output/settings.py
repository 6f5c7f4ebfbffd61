"""The settings of runs side by side: each run's resolved scenario (the metrics JSON's
"settings"), flattened to dotted keys, and the keys in which the runs differ.

`compare` labels runs by these (a rho 10 and a rho 20 run of one scenario read
`rho=10` and `rho=20`, not both `hinf`) and shows them as columns. A JSON written
before runs recorded their settings has none: its run counts as differing from the
others in no key.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

# Keys that name a run rather than set it (the label shows the name already).
NOT_SETTINGS = ("name",)


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"controller": {"rho": 10}} -> {"controller.rho": 10}; lists stay values."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, f"{dotted}."))
        else:
            out[dotted] = value
    return out


def run_settings(metrics: Mapping[str, Any]) -> dict[str, Any] | None:
    """A run's settings as dotted keys, or None when its JSON holds none."""
    settings = metrics.get("settings")
    return flatten(settings) if isinstance(settings, Mapping) else None


def differing(settings: Sequence[Mapping[str, Any] | None]) -> list[str]:
    """The dotted keys whose values are not the same in every run that has settings (a
    key one run lacks differs), in the order they first appear; NOT_SETTINGS left out."""
    known = [s for s in settings if s is not None]
    keys: list[str] = []
    for s in known:
        keys += [k for k in s if k not in keys and k not in NOT_SETTINGS]
    missing = object()
    return [k for k in keys if len({_key(s.get(k, missing)) for s in known}) > 1]


def _key(value: Any) -> str:
    return repr(value)


def short_names(keys: Sequence[str]) -> dict[str, str]:
    """Each dotted key by its last part where that is unique among `keys`
    (controller.rho -> rho), else in full."""
    last = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last, strict=True)}


def value_text(value: Any) -> str:
    """A setting's value in a few characters: numbers by %g, lists in brackets, '-' when
    the run has no such key."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    return str(value)


def settings_text(settings: Mapping[str, Any] | None, keys: Sequence[str]) -> str:
    """ "rho=10, seed=1": a run's values of `keys`, by their short names."""
    if settings is None:
        return "settings not recorded"
    short = short_names(keys)
    return ", ".join(f"{short[k]}={value_text(settings.get(k))}" for k in keys)
