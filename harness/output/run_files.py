"""A run's files read back together: its metrics JSON and its arrays (.npz), checked to
belong to each other.

`unimoto plot` and `unimoto compare` read a RUN.json, then the arrays it names. A file
that is not what it claims to be is bad input (ScenarioError, one line naming the file
and what is wrong; the command line exits 2):

- an .npz that is not a whole zip (cut short, overwritten), or whose arrays do not
  agree in length or width (`arrays.load_arrays`);
- an .npz that belongs to another run. The pair must agree on what both hold: the state
  names, the time of the last sample (`sim_time_s`) and the whole-run RMSE of every
  state (and the estimation RMSE where there is one), recomputed from the arrays as the
  run computed it (docs/metrics.md) to RMSE_RTOL. Both are float64 of the same samples,
  so the files of one run agree to rounding, while another run (another seed, rho,
  plant, duration) differs in the leading digits. A pair that agrees on all of these is
  the same trajectory, so no identifier is needed; it also holds for the JSONs of runs
  made before this check.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from unimoto.harness.output.arrays import RunArrays, load_arrays, tracking_errors
from unimoto.models.base import wrap_angle
from unimoto.models.errors import ScenarioError

# Relative agreement of the JSON's RMSE with the arrays' recomputation (see above).
RMSE_RTOL = 1e-9
TIME_ATOL = 1e-9  # [s]


def arrays_file(json_path: Path, metrics: dict[str, Any]) -> Path:
    """The .npz of a run: the one beside its JSON (they travel together when a folder is
    copied), else the path its "arrays" entry names; ScenarioError when neither exists
    or the entry does not name an .npz."""
    beside = json_path.with_suffix(".npz")
    named = metrics.get("arrays")
    if named is not None and not str(named).endswith(".npz"):
        raise ScenarioError(f"{json_path}: arrays: {named!r} is not an .npz file")
    for candidate in (beside, Path(named) if named else None):
        if candidate is not None and candidate.is_file():
            return candidate
    raise ScenarioError(
        f"{json_path}: its arrays file {Path(named) if named else beside} is missing"
    )


def read_arrays(npz: Path) -> RunArrays:
    """The arrays of RUN.npz; ScenarioError (one line) for a file that is not whole, or
    whose arrays disagree in length or width."""
    npz = Path(npz)
    if npz.suffix != ".npz":
        raise ScenarioError(f"{npz}: not an arrays file (expected RUN.npz)")
    if not npz.is_file():
        raise ScenarioError(f"{npz}: arrays file not found (written by `unimoto run`)")
    try:
        arrays = load_arrays(npz)
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise ScenarioError(
            f"{npz}: not a run's arrays file (not a whole .npz: {_first_line(exc)})"
        ) from None
    except (ValueError, KeyError) as exc:
        raise ScenarioError(f"{npz}: not a run's arrays file ({_first_line(exc)})") from None
    if len(arrays.t) == 0:
        raise ScenarioError(f"{npz}: not a run's arrays file (no samples)")
    return arrays


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _rms(e: np.ndarray, n: int) -> np.ndarray:
    if len(e) == 0:
        return np.full(n, np.nan)
    return np.asarray(np.sqrt(np.mean(e**2, axis=0)))


def _recomputed(arrays: RunArrays) -> dict[str, np.ndarray]:
    """The whole-run RMSE per state (over the samples with a finite state, angles
    wrapped) and, with an estimate, the estimation RMSE: metrics.tracking_metrics."""
    n = len(arrays.state_names)
    ok = np.all(np.isfinite(arrays.x), axis=1)
    out = {"rmse": _rms(tracking_errors(arrays)[ok], n)}
    if arrays.x_hat is not None:
        ok_hat = ok & np.all(np.isfinite(arrays.x_hat), axis=1)
        e = arrays.x_hat - arrays.x
        idx = list(arrays.angle_states)
        if idx:
            e[:, idx] = wrap_angle(e[:, idx])
        out["estimation_rmse"] = _rms(e[ok_hat], n)
    return out


def _agrees(stored: object, value: float) -> bool:
    if stored is None:
        return not np.isfinite(value)
    return isinstance(stored, int | float) and math.isclose(
        float(stored), float(value), rel_tol=RMSE_RTOL, abs_tol=0.0
    )


def check_pair(json_path: Path, metrics: dict[str, Any], npz: Path, arrays: RunArrays) -> None:
    """ScenarioError unless `npz` (read as `arrays`) is the arrays file of the run whose
    metrics `json_path` holds (see the module docstring)."""
    other = f"{json_path}: its arrays file {npz} belongs to another run"
    rmse = metrics.get("rmse") or {}
    if tuple(rmse) != arrays.state_names:
        raise ScenarioError(
            f"{other} (states {', '.join(arrays.state_names)}; the JSON's rmse has "
            f"{', '.join(map(str, rmse)) or 'none'})"
        )
    sim_time = metrics.get("sim_time_s")
    t_end = float(arrays.t[-1])
    if isinstance(sim_time, int | float) and not math.isclose(
        float(sim_time), t_end, rel_tol=0.0, abs_tol=TIME_ATOL
    ):
        raise ScenarioError(f"{other} (it ends at t = {t_end:g} s, the JSON at {sim_time:g} s)")
    for key, values in _recomputed(arrays).items():
        stored = metrics.get(key)
        if not isinstance(stored, dict):
            raise ScenarioError(f"{other} (it has an estimate, the JSON no {key})")
        for name, value in zip(arrays.state_names, values, strict=True):
            if not _agrees(stored.get(name), value):
                raise ScenarioError(
                    f"{other} ({key}.{name} is {stored.get(name)} in the JSON, "
                    f"{value:.6g} from the arrays)"
                )
    if arrays.x_hat is None and "estimation_rmse" in metrics:
        raise ScenarioError(f"{other} (the JSON has an estimation_rmse, the arrays no estimate)")


def read_run(json_path: Path, metrics: dict[str, Any]) -> tuple[Path, RunArrays]:
    """The .npz of the run whose metrics `json_path` holds, and its arrays, checked to be
    whole and to belong to it."""
    npz = arrays_file(json_path, metrics)
    arrays = read_arrays(npz)
    check_pair(json_path, metrics, npz, arrays)
    return npz, arrays
