"""What the suite prints: a short summary, then only the figures that moved or regressed.

The summary says how many scenarios ran and with which statuses, whether the figures were
compared exactly or with tolerances (the fingerprint, in plain words), and how many held
figures stayed equal, moved by less than SHOWN_RTOL (plus the atol) or moved more. Only the
last, and every regression, are listed (at most MAX_ROWS rows, the largest changes
first); `--verbose` prints every figure of every run. A change is a percentage while the
figure stays within a factor of ten of its baseline, else a factor ("5.91e+41x smaller"),
so a baseline figure of 1.9e+43 against a run's 31 reads as what it is, not as "-100.0%".
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from unimoto.harness.batch.baseline import COMPARED
from unimoto.harness.batch.exactness import EXACT_RTOL

# A held figure that moved by more than this (relative to its baseline) plus the
# baseline's atol is listed.
SHOWN_RTOL = 0.01
DEFAULT_ATOL = 1e-5
# At most this many figures are listed (regressions first, then the largest changes).
MAX_ROWS = 20
# Their prefixes in the printed table.
LABEL = {"rmse": "", "estimation_rmse": "est.", "path_rmse": "path.", "consistency": "cons.",
         "attenuation": "att."}  # fmt: skip


def num(v: Any) -> str:
    return "-" if v is None else f"{v:.4e}" if isinstance(v, float) else str(v)


def change(value: float | None, ref: float | None) -> str:
    """The change from `ref` to `value`: a percentage within a factor of ten, else a factor."""
    if value is None or ref is None:
        return "-"
    if ref == 0.0:
        return "0" if value == 0.0 else "was 0"
    ratio = value / ref
    if ratio <= 0.0 or 0.1 <= ratio <= 10.0:
        return f"{100.0 * (ratio - 1.0):+.1f}%"
    return f"{ratio:.3g}x larger" if ratio > 10.0 else f"{1.0 / ratio:.3g}x smaller"


def relative(value: float | None, ref: float | None) -> float:
    """|value - ref| / |ref| (inf for a missing figure or a baseline of 0 that moved)."""
    if value is None or ref is None:
        return float("inf")
    if value == ref:
        return 0.0
    return abs(value - ref) / abs(ref) if ref != 0.0 else float("inf")


@dataclass(frozen=True)
class Figure:
    """One figure of one run beside its baseline (None where the baseline has none)."""

    scenario: str
    group: str
    key: str
    value: float | None
    baseline: float | None
    held: bool  # compared against the baseline (a status-only entry holds no figure)

    @property
    def label(self) -> str:
        return f"{LABEL.get(self.group, self.group + '.')}{self.key}"


def figures(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> list[Figure]:
    """Every figure of the runs and of their baseline entries, in scenario order."""
    entries = base.get("scenarios", {})
    out: list[Figure] = []
    for name, m in sorted(results.items()):
        entry = entries.get(name) or {}
        held = bool(entry) and entry.get("compare") != "status"
        for group in COMPARED:
            mine, ref = m.get(group) or {}, entry.get(group) or {}
            for key in [*mine, *(k for k in ref if k not in mine)]:
                value, was = mine.get(key), ref.get(key)
                out.append(Figure(name, group, key, value, was, held and was is not None))
    return out


def _table(rows: Sequence[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]


def full_table(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> list[str]:
    """Every figure of every run (`--verbose`)."""
    rows = [("scenario", "status", "figure", "value", "baseline", "change")]
    seen: set[str] = set()
    for f in figures(results, base):
        first = f.scenario not in seen
        seen.add(f.scenario)
        status = str(results[f.scenario].get("status")) if first else ""
        how = change(f.value, f.baseline) if f.held or f.baseline is None else "not held"
        rows.append(
            (f.scenario if first else "", status, f.label, num(f.value), num(f.baseline), how)
        )
    for name, m in sorted(results.items()):
        if name not in seen:
            rows.append((name, str(m.get("status")), "-", "-", "-", str(m.get("message", ""))))
    return _table(rows)


def status_line(results: dict[str, dict[str, Any]]) -> str:
    """'30 scenarios: 27 ok, 2 fell, 1 diverged'."""
    statuses = Counter(str(m.get("status")) for m in results.values())
    count = ", ".join(f"{n} {s}" for s, n in sorted(statuses.items(), key=lambda i: -i[1]))
    return f"{len(results)} scenarios: {count}"


def figure_lines(
    results: dict[str, dict[str, Any]], base: dict[str, Any], regressed: set[tuple[str, str, str]]
) -> list[str]:
    """The held figures by how far they moved, and the table of those that moved more than
    SHOWN_RTOL or regressed (`regressed`: their (scenario, group, key))."""
    lines: list[str] = []
    figs = figures(results, base)
    atol = float((base.get("tolerance") or {}).get("atol", DEFAULT_ATOL))

    def moved(f: Figure) -> bool:  # by more than SHOWN_RTOL and more than the atol
        if f.value is None or f.baseline is None:
            return True
        return abs(f.value - f.baseline) > SHOWN_RTOL * abs(f.baseline) + atol

    shown = [f for f in figs if (f.held and moved(f)) or (f.scenario, f.group, f.key) in regressed]
    held = [f for f in figs if f.held]
    rest = [relative(f.value, f.baseline) for f in held if f not in shown]
    equal = sum(1 for r in rest if r <= EXACT_RTOL)
    loose = len(figs) - len(held)
    lines.append(
        f"{len(held)} figures held: {equal} equal, {len(rest) - equal} moved by less than "
        f"{SHOWN_RTOL:.0%} + atol, {len(shown)} moved more or regressed"
        + (" (below)" if shown else "")
        + (f"; {loose} not held (no baseline figure, or a status-only entry)" if loose else "")
    )
    if shown:
        shown.sort(
            key=lambda f: (
                (f.scenario, f.group, f.key) not in regressed,
                -relative(f.value, f.baseline),
            )
        )
        rows = [("scenario", "figure", "value", "baseline", "change")]
        rows += [
            (f.scenario, f.label, num(f.value), num(f.baseline), change(f.value, f.baseline))
            for f in shown[:MAX_ROWS]
        ]
        lines += _table(rows)
        if len(shown) > MAX_ROWS:
            lines.append(f"... and {len(shown) - MAX_ROWS} more (--verbose prints every figure)")
    return lines


def changed_scenarios(lines: list[str]) -> list[str]:
    """The per-scenario 'scenario changed since the baseline' lines folded into one."""
    if len(lines) <= 3:
        return lines
    names = [line.split(":", 1)[0] for line in lines]
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return [
        f"{len(names)} scenarios changed since the baseline was recorded ({shown}): "
        "compared with the tolerances"
    ]
