"""`unimoto margin`: the largest value of one scenario key that a run survives, by bisection.

A value v survives when the run with KEY = v is `ok` for every one of N seeds (the worst
case), and, with ceilings given, each named state's late RMSE is at most its ceiling. The
search assumes survival is monotone in v (it holds below the margin, fails above):

    lo = LO must survive (else the margin is below the range), hi = HI must fail (else it
    is at least HI); while hi > lo (1 + tol): v = sqrt(lo hi) (lo > 0; else (lo + hi) / 2),
    survives ? lo = v : hi = v.

It ends by running lo (1 + tol) itself, so the answer is a checked bracket: the margin
passes and margin (1 + tol) fails; `above` is the lowest value seen to fail, at most
margin (1 + tol). With a step S (a key that takes whole multiples of S only, such as a
latency in control periods) every probe is k S: the bisection runs on k, and the
bracket is k S passes, (k + 1) S fails. `smallest` searches for the smallest value that
survives instead (survival grows with the key: an ice patch's mu), the same search on
the mirrored axis 1 / v (-k with a step): the bracket is then margin passes and
margin / (1 + tol) fails. A probe above a failure that passes
again is reported (`monotone: false`). The seeds of one value run on the batch pool
(workers.run_all); the values one after another. Every decision depends on the runs'
figures only, so the same command gives the same table.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from unimoto.harness.batch.workers import died, ray_map, run_all, worker_count, worker_plants
from unimoto.harness.loop import StopFlag
from unimoto.harness.plants.cache import PlantCache
from unimoto.models.errors import ScenarioError


@dataclass(frozen=True)
class Probe:
    """One value tried: per seed its status and late RMSE of the ceilinged states."""

    value: float
    survived: bool
    statuses: tuple[str, ...]
    late_rmse: tuple[dict[str, float | None], ...]


@dataclass(frozen=True)
class Margin:
    """The answer: margin (None: even LO fails), above (the failing value, None: HI passes),
    whether the bracket margin / margin (1 + tol) was checked, and every probe in order.
    smallest: the search for the smallest survivor, where `above` is the failure below
    the margin (None: LO passes; margin None: even HI fails)."""

    key: str
    lo: float
    hi: float
    tol: float
    seeds: tuple[int, ...]
    margin: float | None
    above: float | None
    monotone: bool
    probes: list[Probe] = field(default_factory=list)
    step: float | None = None
    smallest: bool = False

    @property
    def bracketed(self) -> bool:
        """The margin passed and margin (1 + tol) failed (margin + step with a step), both
        run."""
        if self.margin is None or self.above is None or not self.monotone:
            return False
        if self.smallest:  # above: the failure below the margin
            if self.step is not None:
                return self.above >= self.margin - self.step * (1.0 + 1e-9)
            return self.above >= self.margin / (1.0 + self.tol) * (1.0 - 1e-12)
        if self.step is not None:
            return self.above <= self.margin + self.step * (1.0 + 1e-9)
        return self.above <= self.margin * (1.0 + self.tol) * (1.0 + 1e-12)


def margin_job(
    source: str,
    overrides: tuple[str, ...],
    backend: str,
    plants: PlantCache | None = None,
    stop: StopFlag | None = None,
) -> dict[str, Any]:
    """One run of a probe (here, or in a pool's worker): its status and late RMSE."""
    from unimoto.harness.run import run
    from unimoto.harness.scenario import load_named

    try:
        scn = load_named(source, list(overrides))
        out = run(
            scenario=scn,
            out_dir=None,
            source=source,
            plants=plants if plants is not None else worker_plants(),
            stop=stop,
            backend=backend,  # type: ignore[arg-type]
        )
    except ScenarioError as exc:
        return {"status": "error", "message": str(exc), "late_rmse": {}}
    return {"status": out.metrics["status"], "late_rmse": out.metrics.get("late_rmse", {})}


def _survives(result: dict[str, Any], ceilings: dict[str, float]) -> bool:
    if result is None or not isinstance(result, dict) or result.get("status") != "ok":
        return False
    late = result.get("late_rmse", {})
    return all(late.get(k) is not None and late[k] <= c for k, c in ceilings.items())


def find_margin(
    source: str,
    key: str,
    lo: float,
    hi: float,
    *,
    seeds: Sequence[int],
    tol: float = 0.05,
    ceilings: dict[str, float] | None = None,
    overrides: Sequence[str] = (),
    jobs: int = 1,
    backend: str = "auto",
    stop: StopFlag | None = None,
    max_probes: int = 40,
    pool: str = "local",
    address: str | None = None,
    step: float | None = None,
    smallest: bool = False,
) -> Margin:
    """The margin of `key` in [lo, hi] (0 <= lo < hi; see the module's text). pool: the
    seeds of a probe on local processes (`jobs` of them) or as Ray tasks (`jobs` CPUs of
    a local Ray, or the cluster at `address`): the same runs, the same table. step: every
    probe a whole multiple of it (lo and hi must be). smallest: the smallest value that
    survives instead (survival grows with the key: a friction), lo > 0 without a step."""
    if not (0.0 <= lo < hi) or tol <= 0.0:
        raise ScenarioError(f"--range {lo:g} {hi:g} --tol {tol:g}: need 0 <= LO < HI, TOL > 0")
    if smallest and step is None and lo <= 0.0:
        raise ScenarioError(f"--range {lo:g} {hi:g} --smallest: need LO > 0 (or a --step)")
    if step is not None:
        if not step > 0.0 or not all(_whole(v / step) for v in (lo, hi)):
            raise ScenarioError(
                f"--step {step:g}: need STEP > 0 with LO and HI whole multiples of it"
            )
    ceilings = dict(ceilings or {})
    stop = stop if stop is not None else StopFlag()
    probes: list[Probe] = []
    known: dict[float, bool] = {}

    def survives(v: float) -> bool:
        if v in known:
            return known[v]
        calls = [(source, (*overrides, f"{key}={v!r}", f"seed={s}"), backend) for s in seeds]
        results: list[Any]
        if pool == "ray":
            n = worker_count(jobs, len(calls))
            got = ray_map(margin_job, calls, workers=n, address=address)
            results = [
                {"status": "error", "message": died(r)} if isinstance(r, Exception) else r
                for r in got
            ]
        else:
            results = run_all(margin_job, calls, jobs=jobs, stop=stop)
        errors = [r for r in results if isinstance(r, dict) and r.get("status") == "error"]
        if errors:
            raise ScenarioError(str(errors[0]["message"]))
        ok = all(_survives(r, ceilings) for r in results)
        probes.append(
            Probe(
                value=v,
                survived=ok,
                statuses=tuple(str(r.get("status")) if r else "not run" for r in results),
                late_rmse=tuple(
                    {k: (r or {}).get("late_rmse", {}).get(k) for k in ceilings} for r in results
                ),
            )
        )
        known[v] = ok
        return ok

    def answer(margin: float | None, above: float | None, monotone: bool = True) -> Margin:
        return Margin(key, lo, hi, tol, tuple(seeds), margin, above, monotone, probes, step,
                      smallest)  # fmt: skip

    if not smallest:
        return answer(*_largest(survives, lo, hi, tol, step, max_probes))
    # The smallest survivor: the largest one on the mirrored axis, u = 1 / v (k -> -k
    # with a step), the probes run at v as ever.
    if step is not None:
        m, f, mono = _largest(lambda u: survives(-u), -hi, -lo, tol, step, max_probes)
        return answer(None if m is None else -m, None if f is None else -f, mono)
    m, f, mono = _largest(lambda u: survives(1.0 / u), 1.0 / hi, 1.0 / lo, tol, None,
                          max_probes)  # fmt: skip
    return answer(None if m is None else 1.0 / m, None if f is None else 1.0 / f, mono)


def _largest(
    survives: Callable[[float], bool],
    lo: float,
    hi: float,
    tol: float,
    step: float | None,
    max_probes: int,
) -> tuple[float | None, float | None, bool]:
    """(margin, lowest failure seen, monotone) of the largest survivor in [lo, hi] (the
    module's text); lo may be negative with a step (the mirrored axis)."""
    if not survives(lo):
        return None, lo, True
    if survives(hi):
        return hi, None, True
    if step is not None:
        ka, kb = round(lo / step), round(hi / step)  # ka survives, kb fails
        while kb > ka + 1:
            k = (ka + kb) // 2
            if survives(k * step):
                ka = k
            else:
                kb = k
        return ka * step, kb * step, True
    a, b = lo, hi  # a survives, b fails
    for _ in range(max_probes):
        if a > 0.0 and b <= a * (1.0 + tol):
            edge = a * (1.0 + tol)  # >= b: it fails unless survival is not monotone
            if survives(edge):
                return a, b, False
            return a, b, True  # b, the lowest failure seen, is at most edge
        if a == 0.0 and b <= tol:  # zero passes, b <= tol fails: the margin is zero
            return 0.0, b, True
        v = math.sqrt(a * b) if a > 0.0 else 0.5 * (a + b)
        if survives(v):
            a = v
        else:
            b = v
    return a, b, True


def _whole(x: float) -> bool:
    return abs(x - round(x)) <= 1e-9 * max(1.0, abs(x))


def table(m: Margin) -> str:
    """The probes and the answer, as text (what `unimoto margin` prints and writes)."""
    grain = f"step {m.step:g}" if m.step is not None else f"tol {m.tol:g}"
    rows = [f"margin of {m.key} over seeds {list(m.seeds)} ({grain})"]
    rows.append(f"{'value':>14}  survived  statuses")
    for p in m.probes:
        late = (
            ""
            if not any(p.late_rmse)
            else "  late "
            + " ".join(
                ",".join(f"{k}={v:.3g}" if v is not None else f"{k}=-" for k, v in d.items())
                for d in p.late_rmse
            )
        )
        rows.append(f"{p.value:>14.6g}  {'yes' if p.survived else 'no':>8}  "
                    f"{' '.join(p.statuses)}{late}")  # fmt: skip
    if m.margin is None and m.smallest:
        rows.append(f"margin: above {m.hi:g} (the range's high end fails)")
    elif m.margin is None:
        rows.append(f"margin: below {m.lo:g} (the range's low end fails)")
    elif m.above is None and m.smallest:
        rows.append(f"margin: at most {m.lo:g} (the range's low end passes)")
    elif m.above is None:
        rows.append(f"margin: at least {m.hi:g} (the range's high end passes)")
    else:
        rows.append(
            f"margin: {m.margin:.6g} passes, {m.above:.6g} fails"
            + ("" if m.monotone else " (not monotone: a larger value passed again)")
        )
    return "\n".join(rows)


def as_json(m: Margin) -> dict[str, Any]:
    """The margin as the JSON `unimoto margin` writes."""
    return {
        "key": m.key,
        "range": [m.lo, m.hi],
        "tol": m.tol,
        "step": m.step,
        "smallest": m.smallest,
        "seeds": list(m.seeds),
        "margin": m.margin,
        "above": m.above,
        "bracketed": m.bracketed,
        "monotone": m.monotone,
        "probes": [
            {
                "value": p.value,
                "survived": p.survived,
                "statuses": list(p.statuses),
                "late_rmse": list(p.late_rmse),
            }
            for p in m.probes
        ],
    }
