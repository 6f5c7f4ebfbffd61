"""`unimoto inspect RUN.rrd|RUN.json`: a short text description of a run's output.

For a recording: its entities with their row counts, the sim_time range, and the
status and RMSE of the metrics document stored in it (/docs/metrics). For a
metrics JSON: scenario, status, message, simulated time, RMSE, late RMSE,
estimation RMSE and warnings. A missing or unreadable file, or a JSON that is not a
metrics file (`read_metrics`), raises ScenarioError ("<path>: <what>"), which the
command line maps to exit code 2.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from unimoto.harness.output.recording_read import read_text, summarize
from unimoto.models.errors import ScenarioError


def _fmt_errors(values: Any) -> str:
    """{'x': 0.0021, ...} -> 'x 0.0021  y ...' (or '-' when absent)."""
    if not isinstance(values, dict) or not values:
        return "-"
    parts = []
    for k, v in values.items():
        parts.append(f"{k} {v:.4g}" if isinstance(v, int | float) else f"{k} {v}")
    return "  ".join(parts)


def method_name(m: dict[str, Any], role: str = "controller") -> str:
    """The controller (or estimator) of a run's metrics: the built-in kind, or a plugin's
    factory (or object type) and params."""
    plugin = (m.get("plugins") or {}).get(role)
    if not plugin:
        return str(m.get(role, "-"))
    name = str(plugin.get("factory") or plugin.get("object") or "plugin")
    params = plugin.get("params") or {}
    return name + (" " + ",".join(f"{k}={v}" for k, v in params.items()) if params else "")


def describe_metrics(m: dict[str, Any]) -> list[str]:
    """The lines that describe a metrics dict (docs/metrics.md)."""
    lines = [
        f"scenario: {m.get('scenario', '-')}  vehicle: {m.get('vehicle', '-')}  "
        f"plant: {m.get('plant', '-')}",
        f"controller: {method_name(m)}  estimator: {method_name(m, 'estimator')}",
        f"status: {m.get('status', '-')}" + (f"  ({m['message']})" if m.get("message") else ""),
    ]
    if "sim_time_s" in m or "wall_time_s" in m:
        lines.append(
            f"sim time: {m.get('sim_time_s', float('nan')):.3f} s  "
            f"wall time: {m.get('wall_time_s', float('nan')):.3f} s"
        )
    lines.append(f"rmse: {_fmt_errors(m.get('rmse'))}")
    lines.append(f"late rmse: {_fmt_errors(m.get('late_rmse'))}")
    if "estimation_rmse" in m:
        lines.append(f"estimation rmse: {_fmt_errors(m['estimation_rmse'])}")
    lines.extend(describe_perturbations(m))
    warnings = m.get("warnings") or []
    lines.append(f"warnings: {len(warnings)}")
    lines.extend(f"  - {w}" for w in warnings)
    return lines


def perturbation_label(p: dict[str, Any]) -> str:
    """One perturbation of the metrics' list in a few words: its kind, then its
    parameters that are set (`push body=chassis impulse=[0, 20, 0] start=10 ...`)."""
    skip = ("kind", "stream")
    parts = [str(p.get("kind", "?"))]
    for k, v in p.items():
        if k in skip or v is None or v == [] or v == (0.0, 0.0, 0.0) or v == [0.0, 0.0, 0.0]:
            continue
        parts.append(f"{k}={_short(v)}")
    return " ".join(parts)


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    if isinstance(v, dict):  # a road feature's `placed`: (x, y, heading) to 3 digits
        return "(" + ", ".join(f"{k} {x:.3g}" if isinstance(x, float) else f"{k} {x}"
                               for k, x in v.items()) + ")"  # fmt: skip
    return str(v)


def describe_perturbations(m: dict[str, Any]) -> list[str]:
    """The perturbations of a run (issue 20) and the L2 gain it delivered from the forces
    (docs/metrics.md), a line each; none for a run without perturbations."""
    perts = m.get("perturbations") or []
    if not isinstance(perts, list) or not perts:
        return []
    lines = [f"perturbations: {len(perts)}"]
    lines.extend(f"  - {perturbation_label(p)}" for p in perts if isinstance(p, dict))
    gain = m.get("l2_gain")
    if isinstance(gain, dict) and isinstance(gain.get("run"), dict):
        rho = gain.get("rho")
        run = gain["run"]
        lines.append(
            f"l2 gain (||e||_Q / ||d||): run {_gain(run)}"
            + (f"  (rho {rho:g})" if isinstance(rho, int | float) else "")
        )
        for w in gain.get("windows") or []:
            lines.append(
                f"  - {w.get('kind')} #{w.get('perturbation')} "
                f"[{w.get('start', 0.0):g}, {w.get('end', 0.0):g}] s: {_gain(w)}"
            )
    return lines


def _gain(g: dict[str, Any]) -> str:
    v = g.get("gain")
    return "-" if not isinstance(v, int | float) else f"{v:.4g}"


# What a run's metrics file holds, at least: key -> the JSON types it may have.
_METRICS_KEYS: dict[str, tuple[type, ...]] = {"scenario": (str,), "status": (str,), "rmse": (dict,)}
_OPTIONAL_KEYS: dict[str, tuple[type, ...]] = {
    "message": (str,),
    "sim_time_s": (int, float),
    "wall_time_s": (int, float),
    "late_rmse": (dict,),
    "estimation_rmse": (dict,),
    "warnings": (list,),
    "arrays": (str,),
    "recording": (str,),
}


def read_metrics(path: Path) -> dict[str, Any]:
    """The metrics dict of a run's RUN.json; ScenarioError (one line) for anything else."""
    path = Path(path)
    try:
        m = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a folder, not a metrics file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError(f"{path}: not a metrics file (not JSON: {first})") from None
    if not isinstance(m, dict):
        raise ScenarioError(
            f"{path}: not a metrics file (the top level is a {type(m).__name__}, not an object)"
        )
    for key in _METRICS_KEYS:
        if key not in m:
            raise ScenarioError(f"{path}: not a metrics file (no {key!r})")
    for key, types in {**_METRICS_KEYS, **_OPTIONAL_KEYS}.items():
        v = m.get(key)
        if key in m and (not isinstance(v, types) or isinstance(v, bool)):
            raise ScenarioError(
                f"{path}: not a metrics file ({key!r} is a {type(v).__name__}, "
                f"expected {' or '.join(t.__name__ for t in types)})"
            )
    return m


def _describe_json(path: Path) -> str:
    return "\n".join([f"{path}", *describe_metrics(read_metrics(path))])


def _describe_rrd(path: Path) -> str:
    s = summarize(path)
    span = (
        f"sim_time {s.time_range[0]:.3f} .. {s.time_range[1]:.3f} s"
        if s.time_range
        else "no sim_time data"
    )
    lines = [
        f"{path}: application {s.application_id}, {span}, "
        + ("blueprint stored" if s.has_blueprint else "no blueprint")
    ]
    if "/docs/metrics" in s.rows:
        try:
            m = json.loads(read_text(path, "/docs/metrics"))
        except (ScenarioError, json.JSONDecodeError):
            m = None
        if isinstance(m, dict):
            lines.append(f"status: {m.get('status', '-')}")
            lines.append(f"rmse: {_fmt_errors(m.get('rmse'))}")
        else:
            lines.append("metrics: unreadable")
    else:
        lines.append("metrics: none stored")
    width = max((len(e) for e in s.rows), default=0)
    lines.append(f"entities ({len(s.rows)}):")
    for entity, rows in s.rows.items():
        tag = "  +static" if entity in s.static and rows else ("  static" if not rows else "")
        lines.append(f"  {entity:<{width}}  {rows:>7}{tag}")
    return "\n".join(lines)


def describe(path: Path) -> str:
    """A text description of RUN.rrd or RUN.json (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such file")
    match path.suffix.lower():
        case ".rrd":
            return _describe_rrd(path)
        case ".json":
            return _describe_json(path)
        case _:
            raise ScenarioError(f"{path}: expected a .rrd recording or a .json metrics file")
