"""The bench's own logic (no timing claims, nothing compiled): which background compiles it
stops, the targets it checks, and its --only option."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from unimoto.harness.bench import loop as bl
from unimoto.harness.bench import report
from unimoto.harness.cli import main


def _sleeper(cache: Path) -> subprocess.Popen[bytes]:
    """A process that looks like harness/pipeline/warm.py filling `cache` (its module name in
    its command line, the cache folder in its environment)."""
    return subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(60)", bl.WARM_MODULE],
        env={"NUMBA_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"},
    )


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux's /proc")
def test_stop_warm_kills_only_the_compiles_of_its_own_cache(tmp_path: Path) -> None:
    mine, other = _sleeper(tmp_path / "a"), _sleeper(tmp_path / "b")
    try:
        time.sleep(0.3)  # both exec'd
        assert bl._warm_processes(str(tmp_path / "a")) == [mine.pid]
        assert bl._stop_warm(str(tmp_path / "a")) == 1
        assert mine.wait(timeout=5) != 0  # killed
        assert other.poll() is None  # another cache's compile runs on
        assert bl._stop_warm(str(tmp_path / "a")) == 0
    finally:
        for p in (mine, other):
            p.kill()
            p.wait()


def test_targets_are_the_issue_s() -> None:
    t = report.TARGETS
    assert t["motorcycle.loop_over_replay"] == ("<=", 2.2)
    assert t["motorcycle.run_over_replay"] == ("<=", 2.8)
    assert t["unicycle.loop_over_replay"] == ("<=", 1.3)
    assert t["unicycle.run_over_replay"] == ("<=", 1.8)
    assert t["riccati_n3_ratio"] == t["riccati_n7_ratio"] == (">=", 15.0)
    assert t["cold_start.unicycle.auto.wall_s"] == ("<=", 20.0)
    assert t["cold_start.motorcycle.auto.wall_s"] == ("<=", 40.0)
    assert t["warm_start_s"] == ("<=", 0.5)
    assert t["peak_rss_mb"] == ("<=", 400.0)


def test_a_figure_not_measured_is_neither_met_nor_missed() -> None:
    figures = {"cold_start": {"unicycle": {"auto": {"wall_s": 12.0}}}}
    assert report._meets(report._value(figures, "cold_start.unicycle.auto.wall_s"), ("<=", 20.0))
    assert (
        report._meets(report._value(figures, "cold_start.motorcycle.auto.wall_s"), ("<=", 40))
        is None
    )
    assert report._value(figures, "cold_start.motorcycle.auto.wall_s") is None


def test_bench_only_refuses_an_unknown_part(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--only", "riccati,nope"]) == 2
    assert "unknown part 'nope'" in capsys.readouterr().err
