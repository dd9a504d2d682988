"""The documentation: the site builds with ``mkdocs build --strict`` (as ``make docs`` does,
notebooks executed), its API reference shows every public module and every name of
``sleighsync.__all__``, and the three tutorial notebooks run from any folder, their own
``assert`` cells checking the physics they show."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import nbformat
import pytest
import yaml

import sleighsync

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NOTEBOOKS = sorted((DOCS / "tutorials").glob("*.ipynb"))


def _hook(name: str):
    spec = importlib.util.spec_from_file_location(name, DOCS / "hooks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_hooks_find_every_public_module_and_export():
    api = _hook("api_pages")
    modules = api.public_modules()
    # what the import system sees, walked independently of the hook's file reading
    import pkgutil
    walked = {"sleighsync"} | {m.name for m in pkgutil.walk_packages(sleighsync.__path__,
                                                                      "sleighsync.")
                               if not any(p.startswith("_") for p in m.name.split("."))}
    assert set(modules) == walked
    exports = dict(api.exports())
    assert sorted(exports) == sorted(n for n in sleighsync.__all__ if not n.startswith("__"))
    for name, path in exports.items():  # each export is defined where the table says
        module, _, attr = path.rpartition(".")
        assert getattr(importlib.import_module(module), attr) is getattr(sleighsync, name), name


def test_sphinx_roles_become_references_or_code():
    roles = _hook("sphinx_roles")
    import griffe

    pkg = griffe.load("sleighsync", search_paths=[str(ROOT / "src")])
    stab = pkg["stability"]
    text = roles._rewrite(":mod:`.floquet` and :func:`~sleighsync.simulate.simulate`, "
                          ":data:`~sleighsync.limits.MAX_TASKS`, :func:`nothing_here`, "
                          ":mod:`sleighsync.engine._runner`", stab, pkg)
    assert text == ("[`floquet`][sleighsync.stability.floquet] and "
                    "[`simulate`][sleighsync.simulate.simulate], "
                    "[`MAX_TASKS`][sleighsync.limits.MAX_TASKS], `nothing_here`, "
                    "`sleighsync.engine._runner`")
    table = roles._rewrite("a\n===  ===\nx    y\n===  ===\n1    2\n===  ===\nb", stab, pkg)
    assert table.splitlines()[1] == "```text" and table.splitlines()[-2] == "```"
    assert roles._rewrite("or in Python::\n\n    x = 1", stab, pkg) == "or in Python:\n\n    x = 1"


def test_nav_lists_every_page_and_the_tutorials():
    class Loader(yaml.SafeLoader):
        pass

    for tag in ("!ENV", "!relative"):
        Loader.add_constructor(tag, lambda loader, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"), Loader=Loader)

    def pages(nav):
        for item in nav:
            value = next(iter(item.values())) if isinstance(item, dict) else item
            yield from (pages(value) if isinstance(value, list) else [value])

    listed = set(pages(config["nav"]))
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*")
               if p.suffix in (".md", ".ipynb") and "hooks" not in p.parts}
    assert listed == on_disk
    assert {f"tutorials/{p.name}" for p in NOTEBOOKS} <= listed and len(NOTEBOOKS) == 3


def test_the_docs_use_commands_that_work_from_any_folder():
    """No repository paths in the pages: no `.venv/bin/` (except in the README's set-up
    section, which is about the source folder), no `examples/*.toml`, no `../shared/`."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    setup = re.search(r"^## Set-up.*?(?=^## )", readme, re.M | re.S).group(0)
    texts = {"README.md": readme.replace(setup, "")}
    texts |= {p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8")
              for p in [*DOCS.glob("*.md"), *DOCS.glob("api/*.md"), *NOTEBOOKS]}
    for name, text in texts.items():
        for bad in (".venv/bin/", "examples/fig5.toml", "examples/sweep-small.toml",
                    "../shared", "shared/paper"):
            assert bad not in text, f"{name}: {bad}"


def test_citation_and_changelog_follow_the_version():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert str(cff["version"]) == pyproject["project"]["version"] == sleighsync.__version__
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["license"] == pyproject["project"]["license"] == "MIT"
    assert cff["message"] and cff["authors"] and cff["title"].startswith("sleighsync")
    (paper,) = cff["references"]  # CFF requires type, title and authors on a reference
    assert paper["title"] == "Synchronization of a pair of nonholonomic oscillators"
    assert paper["type"] and paper["authors"] and "anti-phase" in paper["abstract"]
    assert paper["title"] in (DOCS / "paper.md").read_text(encoding="utf-8")
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert re.search(rf"^## \[{re.escape(sleighsync.__version__)}\] - \d{{4}}-\d\d-\d\d$",
                     changelog, re.M)
    assert "## [Unreleased]" in changelog


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    """``mkdocs build --strict``: a broken link, an unresolved reference, a warning from a
    docstring or a failing notebook cell fails the build. Run from another folder."""
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    env.pop("SLEIGHSYNC_DOCS_EXECUTE", None)  # the notebooks run, as in `make docs`
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                        str(ROOT / "mkdocs.yml"), "--site-dir", str(site)], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-6000:]
    assert "WARNING -" not in r.stderr, r.stderr[-6000:]  # mkdocs' own (a kernel's may pass)

    api = _hook("api_pages")
    html = "\n".join(p.read_text(encoding="utf-8") for p in (site / "api").rglob("*.html"))
    html += (site / "cli" / "index.html").read_text(encoding="utf-8")
    for module in api.public_modules():
        assert f'id="{module}"' in html, module
    for name, path in api.exports():
        assert f'id="{path}"' in html, name
    assert ":func:`" not in html and ":mod:`" not in html and "::</p>" not in html
    cli = (site / "cli" / "index.html").read_text(encoding="utf-8")
    assert "sleighsync example" in cli and "usage: sleighsync sweep" in cli
    assert "Keep a Changelog" in (site / "changelog" / "index.html").read_text(encoding="utf-8")
    for nb in NOTEBOOKS:  # rendered with their outputs: figures and the printed numbers
        page = (site / "tutorials" / nb.stem / "index.html").read_text(encoding="utf-8")
        assert "data:image/png;base64" in page and "Traceback" not in page, nb.name
    stability = (site / "tutorials" / "03-stability" / "index.html").read_text(encoding="utf-8")
    assert "anti-phase, headings aligned" in stability


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_tutorial_runs_from_any_folder(path, tmp_path):
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code), \
        "commit notebooks without outputs (they are executed by the docs build and here)"
    asserting = [c for c in code if re.search(r"^\s*assert ", c.source, re.M)]
    assert len(asserting) >= 3, "a tutorial checks what it shows"
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert all(c.execution_count for c in code)
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors
    images = sum("image/png" in o.get("data", {}) for c in code for o in c.outputs)
    assert images >= 2, f"{path.name}: {images} figures"
    assert list(tmp_path.iterdir()) == [], "a tutorial writes no files where it runs"
