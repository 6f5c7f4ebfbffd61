"""The installed distribution: one import package, its data found from anywhere."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from tests.helpers import ROOT


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # A copy of the tree, so that the build leaves nothing in the checkout.
    src = out / "src"
    skip = shutil.ignore_patterns(".git", "build", "runs", "*.egg-info", "__pycache__", ".*cache")
    shutil.copytree(ROOT, src, ignore=skip)
    res = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
         "-w", str(out), str(src)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    (whl,) = out.glob("unimoto-*.whl")
    return whl


def test_wheel_holds_one_top_level_package_and_its_data(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"unimoto", next(t for t in tops if t.endswith(".dist-info"))}
    for data in (
        "unimoto/assets/mjcf/unicycle.xml",
        "unimoto/assets/mjcf/motorcycle.xml",
        "unimoto/assets/mjcf/benchmark_bicycle.xml",
        "unimoto/scenarios/unicycle_circle.yaml",
        "unimoto/scenarios/baseline.json",
        "unimoto/scenarios/sweeps/table_7_4_motorcycle_mass.yaml",
        "unimoto/py.typed",
    ):
        assert data in names
    # Every package folder of the source is in the wheel (pyproject.toml lists them by hand).
    folders = {"api": "unimoto", "models": "unimoto/models", "controllers": "unimoto/controllers",
               "estimators": "unimoto/estimators", "harness": "unimoto/harness"}  # fmt: skip
    for folder, pkg in folders.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.relative_to(ROOT / folder).as_posix()
            assert f"{pkg}/{rel}" in names, f"{folder}/{rel} is not in the wheel"
    shipped = {Path(n).stem for n in names if n.startswith("unimoto/scenarios/") and
               n.endswith(".yaml") and n.count("/") == 2}  # fmt: skip
    assert shipped == {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}


def test_wheel_runs_a_shipped_scenario_from_a_folder_that_shadows_generic_names(
    wheel: Path, tmp_path: Path
) -> None:
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    # The dependencies from the environment running the tests (a venv or the system's):
    # a .pth file puts its site-packages behind the new venv's own, where the wheel goes
    # (system_site_packages would reach the base interpreter, not a venv's packages).
    inner = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    outer = sysconfig.get_paths()["purelib"]
    (Path(inner) / "zz_outer_site.pth").write_text(outer + "\n")
    res = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
         str(wheel)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    work = tmp_path / "work"
    (work / "harness").mkdir(parents=True)
    (work / "harness" / "__init__.py").write_text("raise ImportError('the user harness')\n")
    (work / "models.py").write_text("raise ImportError('the user models')\n")
    # The interpreted backend: compiling is not what this test is about.
    env = {**os.environ, "CI": "true", "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)

    def unimoto(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(py), "-m", "unimoto", *args],
            cwd=work, capture_output=True, text=True, env=env, timeout=600,
        )  # fmt: skip

    where = subprocess.run(
        [str(py), "-c", "import unimoto; print(unimoto.__file__)"],
        cwd=work, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert str(env_dir) in where.stdout, where
    listed = unimoto("list")
    assert listed.returncode == 0, listed.stderr
    names = {line.split()[0] for line in listed.stdout.splitlines() if line.startswith("  ")}
    shipped = [*(ROOT / "scenarios").glob("*.yaml"), *(ROOT / "scenarios/sweeps").glob("*.yaml")]
    assert names == {p.stem for p in shipped}
    ran = unimoto("run", "unicycle_circle", "--set", "duration=2", "--backend", "interpreted")
    assert ran.returncode == 0, ran.stderr
    for suffix in (".json", ".rrd", ".npz"):
        assert (work / "runs" / f"unicycle_circle{suffix}").is_file()
