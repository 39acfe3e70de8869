"""The package works from a non-editable install: data files ship inside the wheel."""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from helpers import REPO
from test_appendix_i import REPORT


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(out), str(REPO)],
        check=True, capture_output=True,
    )
    (whl,) = out.glob("ridejax-*.whl")
    return whl


def test_wheel_ships_builtin_vehicle_and_catalog(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "ridejax/data/m151a1.veh" in names
    for t in ("LEVELRD", "BUMP6", "BUMPS3", "ROUND3", "ROUND6", "ROUND8", "ROUND12"):
        assert f"ridejax/data/terrains/{t}.ter" in names


def _outer_site_packages() -> list[str]:
    """Where the running interpreter finds its packages (jax, numpy, ...): its
    site-packages, and the user's if enabled, whatever kind of environment it is (a venv,
    a conda env or the system Python)."""
    import site

    dirs = list(site.getsitepackages())
    if site.ENABLE_USER_SITE:
        dirs.append(site.getusersitepackages())
    return [d for d in dirs if os.path.isdir(d)]


def test_installed_wheel_runs_the_quickstart(wheel, tmp_path):
    """The wheel, installed into a fresh venv that sees the running environment's packages.

    ``--system-site-packages`` would show the *base* interpreter's packages, not a venv's or
    a conda env's; instead the fresh venv gets a ``.pth`` file listing the running
    interpreter's site-packages (after its own, so the wheel's ridejax comes first; the
    folders are added without their own ``.pth`` files, so an editable install of
    ridejax there stays invisible).  The wheel is installed by the running pip into the
    new venv's site-packages, so the venv needs no pip of its own.

    It is also the default suite's run made as a user makes it: XLA's own flags (the
    suite's compile-time flags, tests/conftest.py, are not passed on), checked against the
    report's Appendix I figures with tests/test_appendix_i.py's tolerances.
    """
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True).stdout.strip()
    (Path(purelib) / "_outer_environment.pth").write_text(
        "\n".join(_outer_site_packages()) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--target", purelib, str(wheel)], check=True,
                   capture_output=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "XLA_FLAGS")}
    code = (
        "import ridejax, sys, json; assert 'site-packages' in ridejax.__file__, ridejax.__file__;"
        "from ridejax.cli import main; sys.exit(main(['ride', 'm151a1', '--json', '--no-cache']))"
    )
    out = subprocess.run([str(py), "-c", code], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True)
    res = json.loads(out.stdout)
    assert res["terrain_name"] == "BUMPS3" and res["speed_mph"] == 10.0
    assert round(res["length_of_run_s"], 1) == REPORT["length_of_run_s"]
    for key in ("peak_g", "rms_g"):
        assert abs(res[key] - REPORT[key]) / REPORT[key] < 0.10, (key, res[key])
    assert abs(res["absorbed_power_w"] - REPORT["absorbed_power_w"]) < 0.10
