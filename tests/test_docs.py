"""The documentation: the site builds with ``mkdocs build --strict`` (as ``make docs`` does,
notebooks executed), its API reference shows every public module and every name of
``sleighsync.__all__``, every public object has a docstring (the reference shows only those),
and the three tutorial notebooks run from any folder, their own ``assert`` cells checking the
physics they show."""

from __future__ import annotations

import ast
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


def _public_objects():
    """``(dotted name, "file:line", has a docstring)`` for every public module, module-level
    function and class, and method and property of a public class (nested classes too), read
    from the source files with ``ast``. Public: no leading underscore in its own name nor in
    any enclosing package, module or class; a property's setter and deleter go with it."""
    src = ROOT / "src"

    def members(body, prefix: str, path: Path):
        for node in body:
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            if node.name.startswith("_") or any(
                    isinstance(d, ast.Attribute) and d.attr in ("setter", "deleter")
                    for d in getattr(node, "decorator_list", [])):
                continue
            name = f"{prefix}.{node.name}"
            yield name, f"{path.relative_to(ROOT)}:{node.lineno}", ast.get_docstring(node)
            if isinstance(node, ast.ClassDef):
                yield from members(node.body, name, path)

    for path in sorted((src / "sleighsync").rglob("*.py")):
        parts = path.relative_to(src).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        module = ".".join(parts)
        yield module, f"{path.relative_to(ROOT)}:1", ast.get_docstring(tree)
        yield from members(tree.body, module, path)


def test_every_public_object_has_a_docstring():
    """The API reference shows only documented objects (``show_if_no_docstring: false``): a
    public function, class, method or property without a docstring would be missing from it."""
    objects = list(_public_objects())
    names = {name for name, _, _ in objects}
    # the walk sees what the reference renders (a check that the walk itself is not empty)
    assert set(_hook("api_pages").public_modules()) <= names
    assert {"sleighsync.simulate.SimulationResult", "sleighsync.params.System.Omega",
            "sleighsync.cli.main", "sleighsync.paper.claims.claim_fig5a"} <= names
    assert not any(".__" in n or "._" in n for n in names)
    missing = [f"{name} ({where})" for name, where, doc in objects if not (doc or "").strip()]
    assert not missing, f"{len(missing)} public objects without a docstring:\n" + \
        "\n".join(missing)


def test_the_reference_hides_undocumented_objects():
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert re.search(r"^\s*show_if_no_docstring:\s*false\b", text, re.M)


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


def test_the_site_ships_its_own_mathjax():
    """The maths renderer comes from the docs extra and is loaded by relative paths only: the
    hook's file list has MathJax's bundle, fonts and TeX extensions from the installed package,
    and mkdocs.yml loads the configuration before the bundle, from the site itself."""
    mj = _hook("mathjax")
    files = mj.site_files()
    bundle = f"{mj.DEST}/{mj.BUNDLE}"
    assert files[bundle].is_file() and files[bundle].stat().st_size > 500_000
    assert any(u.endswith(".woff") for u in files) and any("/extensions/" in u for u in files)
    assert sum(p.stat().st_size for p in files.values()) < 5_000_000  # the site stays small
    config = yaml.safe_load(re.sub(r"!\w+", "", (ROOT / "mkdocs.yml").read_text("utf-8")))
    assert config["extra_javascript"] == ["javascripts/mathjax.js", bundle]
    assert (DOCS / "javascripts" / "mathjax.js").is_file()
    assert "docs/hooks/mathjax.py" in config["hooks"]
    page = ("<p>a</p>\n<!-- Load mathjax -->\n<script src=\"\"> </script>\n<script "
            "type=\"text/x-mathjax-config\">MathJax.Hub.Config({})</script>\n"
            "<!-- End of mathjax configuration -->\n<p>b</p>")
    assert mj.on_post_page(page, None, None) == "<p>a</p>\n\n<p>b</p>"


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
    assert {f"tutorials/{p.name}" for p in NOTEBOOKS} <= listed and len(NOTEBOOKS) == 4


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
    # offline: every script is the site's own, by a relative path, MathJax included
    assert (site / "assets" / "mathjax" / "tex-chtml.js").is_file()
    assert list((site / "assets" / "mathjax" / "output" / "chtml" / "fonts" / "woff-v2").glob(
        "*.woff"))
    pages = sorted(site.rglob("*.html"))
    for page in pages:
        text = page.read_text(encoding="utf-8")
        rel = page.relative_to(site).as_posix()
        assert not re.search(r"<script[^>]*\ssrc=[\"']?(https?:)?//", text), rel
        for link in re.findall(r"<link\b[^>]*>", text):  # stylesheets, fonts, preconnects
            if not re.search(r"\srel=[\"']?(canonical|alternate)\b", link):
                assert not re.search(r"\shref=[\"']?(https?:)?//", link), (rel, link)
        assert 'src=""' not in text and "src=''" not in text, rel
        assert "MathJax.Hub" not in text, rel  # nbconvert's MathJax 2 block is gone
    for page in (site / "index.html", site / "tutorials" / "01-first-run" / "index.html",
                 site / "api" / "core" / "index.html"):
        text = page.read_text(encoding="utf-8")
        (src,) = re.findall(r'<script src="([^"]*tex-chtml\.js)"', text)
        assert not src.startswith("/") and (page.parent / src).resolve().is_file(), page
    assert '<span class="arithmatex">' in (site / "index.html").read_text(encoding="utf-8")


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


def test_the_core_api_page_opens_with_the_front_doors():
    api = _hook("api_pages")
    api._claimed.clear()
    order = api._expand("sleighsync")
    assert order[:2] == ["sleighsync.params", "sleighsync.simulate"], order[:4]
    assert set(order[2:]) >= {"sleighsync.angles", "sleighsync.cli"}
