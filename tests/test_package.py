"""The package as a user gets it: ``python -m build`` makes an sdist and a pure-Python
(``py3-none-any``) wheel that carry the license, the example specs and ``py.typed``, and the
wheel installs into a fresh virtual environment where the command runs, from an empty compile
cache, to the bits of this environment.

The build runs without isolation (``--no-isolation``), from the setuptools, wheel and build of
the dev extra. The fresh environment is made without ``--system-site-packages``, and the wheel
goes in as a user installs it: pip resolves and installs its declared dependencies from the
package index this machine is configured with (about 30 s), so a dependency missing from
``pyproject.toml`` fails here; ``pip check`` then says whether they are all met. That part
reaches the package index: it is marked ``network``.
"""

from __future__ import annotations

import email
import json
import os
import subprocess
import sys
import tarfile
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

import sleighsync
from sleighsync import examples
from sleighsync.cli import main

ROOT = Path(__file__).resolve().parents[1]
VERSION = sleighsync.__version__

pytestmark = pytest.mark.slow  # a build, a fresh environment and a cold Numba compilation


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)
    assert r.returncode == 0, (f"{cmd} exited {r.returncode}:\n{r.stdout[-2000:]}\n"
                               f"{r.stderr[-4000:]}")
    return r


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    # sdist first, then the wheel built from the unpacked sdist: a file missing from the sdist
    # is missing from the wheel too
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)])
    (sdist,) = out.glob("sleighsync-*.tar.gz")
    (wheel,) = out.glob("sleighsync-*.whl")
    return sdist, wheel


@pytest.fixture(scope="module")
def fresh(dist, tmp_path_factory):
    """A fresh virtual environment with the wheel and its dependencies installed; returns its
    bin folder."""
    env_dir = tmp_path_factory.mktemp("fresh-venv")
    venv.EnvBuilder(system_site_packages=False, with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet",
          str(dist[1])], env=_clean_env())
    return env_dir / "bin"


def _clean_env():
    """This environment without what would point the fresh interpreter elsewhere."""
    return {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}


def test_sdist_carries_license_examples_types_and_docs(dist):
    sdist, _ = dist
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    top = f"sleighsync-{VERSION}"
    assert sdist.name == f"{top}.tar.gz"
    for example in examples.names():
        assert f"src/sleighsync/examples/{example}.toml" in names
    for name in ("LICENSE", "README.md", "CHANGELOG.md", "CITATION.cff", "mkdocs.yml",
                 "src/sleighsync/py.typed", "src/sleighsync/examples/__init__.py",
                 "docs/index.md", "tests/test_package.py"):
        assert name in names, name
    notebooks = {n for n in names if n.startswith("docs/tutorials/") and n.endswith(".ipynb")}
    assert len(notebooks) == len(list((ROOT / "docs" / "tutorials").glob("*.ipynb")))
    assert not any("__pycache__" in n or n.endswith((".pyc", ".so")) for n in names)


def test_wheel_metadata_declares_the_spdx_license_and_dependencies(dist):
    _, wheel = dist
    with zipfile.ZipFile(wheel) as zf:
        files = set(zf.namelist())
        meta = email.message_from_bytes(zf.read(f"sleighsync-{VERSION}.dist-info/METADATA"))
        license_text = zf.read(f"sleighsync-{VERSION}.dist-info/licenses/LICENSE").decode()
    assert meta["License-Expression"] == "MIT" and meta["License-File"] == "LICENSE"
    assert license_text == (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Copyright (c) 2026 the sleighsync authors" in license_text
    assert not any(c.startswith("License ::") for c in meta.get_all("Classifier"))
    assert "Typing :: Typed" in meta.get_all("Classifier")
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    from packaging.requirements import Requirement

    def parsed(reqs):  # name, extras and versions, whatever the order of the specifiers
        return sorted((r.name, sorted(r.extras), r.specifier) for r in map(Requirement, reqs))

    declared = [r for r in meta.get_all("Requires-Dist") if "extra ==" not in r]
    assert parsed(declared) == parsed(pyproject["project"]["dependencies"])
    assert {"sleighsync/py.typed", "sleighsync/examples/fig5.toml",
            "sleighsync/examples/sweep-small.toml"} <= files
    # pure Python: one wheel for every platform and Python 3 version, no compiled file
    assert wheel.name == f"sleighsync-{VERSION}-py3-none-any.whl", wheel.name
    assert not any(f.endswith((".so", ".pyd", ".nbi", ".nbc")) for f in files)
    with zipfile.ZipFile(wheel) as zf:
        assert "Root-Is-Purelib: true" in zf.read(
            f"sleighsync-{VERSION}.dist-info/WHEEL").decode()


@pytest.mark.network
def test_the_installed_command_runs_in_a_fresh_environment(fresh, tmp_path, capsys):
    env = _clean_env()
    where = _run([str(fresh / "python"), "-c", "import sleighsync; print(sleighsync.__file__)"],
                 cwd=tmp_path, env=env).stdout.strip()
    assert Path(where).is_relative_to(fresh.parent), where  # the wheel, not the source tree
    check = _run([sys.executable, "-m", "pip", "--python", str(fresh / "python"), "check"],
                 cwd=tmp_path, env=env)
    assert "No broken requirements" in check.stdout
    # what a user's install (and `make reproduce`'s) pulls in: no test, docs or explorer tools
    listed = _run([sys.executable, "-m", "pip", "--python", str(fresh / "python"), "list",
                   "--format", "json"], cwd=tmp_path, env=env).stdout
    names = {p["name"].lower() for p in json.loads(listed)}
    assert {"numba", "numpy", "pandas"} <= names
    assert not names & {"pytest", "selenium", "mkdocs", "panel", "sympy", "ruff"}, names

    exe = str(fresh / "sleighsync")
    usage = _run([exe, "--help"], cwd=tmp_path, env=env).stdout
    for command in ("simulate", "sweep", "example", "orbit", "reproduce"):
        assert command in usage
    assert _run([exe, "example", "fig5"], cwd=tmp_path, env=env).stdout == \
        (ROOT / "src" / "sleighsync" / "examples" / "fig5.toml").read_text(encoding="utf-8")
    listing = _run([exe, "example"], cwd=tmp_path, env=env).stdout.splitlines()
    assert [line.split()[0] for line in listing] == list(examples.names())

    # the same run, in the fresh environment (an empty compile cache: it compiles, and says
    # so on stderr) and in this one: the same numbers
    cache = tmp_path / "numba-cache"
    first = _run([exe, "simulate", "--json", "--t-end", "200"], cwd=tmp_path,
                 env=dict(env, NUMBA_CACHE_DIR=str(cache)))
    got = json.loads(first.stdout)
    assert any("run_lanes" in f.name for f in cache.rglob("*.nbi"))
    assert main(["simulate", "--json", "--t-end", "200"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert got["status"] == "ok" and got["t_reached"] == 200.0
    assert got["residuals"]["momentum"] < 1e-6 and got["residuals"]["power"] < 1e-6
    for key in ("ubar", "thetabar", "platform_amplitude", "n_steps", "average_window"):
        assert got[key] == ref[key], key
