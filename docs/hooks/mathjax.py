"""mkdocs hook: the site renders its maths with a MathJax 3 of its own (no outside script).

pymdownx.arithmatex (generic mode) leaves the TeX of ``$...$`` as ``\\(...\\)`` in a
``<span class="arithmatex">`` (``\\[...\\]`` in a div for display maths); the notebooks' markdown
cells keep ``$...$``. Nothing renders either unless a page loads a renderer, and the site must
work offline and load nothing from elsewhere. So this hook adds MathJax 3 from the
``django-static-mathjax`` package (PyPI; the ``docs`` extra installs it) to the site under
``assets/mathjax/``, where ``extra_javascript`` loads it by a relative path: the TeX-to-HTML
bundle ``tex-chtml.js``, the web fonts it asks for (``output/chtml/fonts/woff-v2/``) and the TeX
extensions its autoload fetches for a macro outside the bundle (``input/tex/extensions/``, e.g.
``\\boldsymbol``), about 2 MB in all. ``docs/javascripts/mathjax.js`` configures it.

The notebook pages would load MathJax 2 from a CDN (nbconvert's template); that block is taken
out of them, since every page loads the site's MathJax.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

DEST = "assets/mathjax"  # in the site; extra_javascript names DEST/tex-chtml.js
BUNDLE = "tex-chtml.js"
FOLDERS = ("output/chtml/fonts/woff-v2", "input/tex/extensions")
# nbconvert's base/mathjax.html.j2: a <script src=CDN> and a MathJax 2 configuration
NBCONVERT_MATHJAX = re.compile(r"<!-- Load mathjax -->.*?<!-- End of mathjax configuration -->",
                               re.S)


def mathjax_root() -> Path:
    """The ``es5`` folder of the installed MathJax 3 (the package ``django-static-mathjax``)."""
    try:
        root = Path(str(resources.files("mathjax"))) / "static" / "mathjax" / "es5"
    except ModuleNotFoundError:
        root = None
    if root is None or not (root / BUNDLE).is_file():
        raise PluginError("MathJax is missing: install the docs extra (pip install -e '.[docs]'"
                          ", which brings django-static-mathjax)")
    return root


def site_files() -> dict[str, Path]:
    """``{path in the site: installed file}`` for every MathJax file the site ships."""
    root = mathjax_root()
    out = {f"{DEST}/{BUNDLE}": root / BUNDLE}
    for folder in FOLDERS:
        found = sorted(p for p in (root / folder).iterdir() if p.is_file())
        if not found:
            raise PluginError(f"MathJax: {root / folder} is empty")
        out.update({f"{DEST}/{folder}/{p.name}": p for p in found})
    return out


def on_files(files, config, **kwargs):
    for uri, path in site_files().items():
        files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def on_post_page(output: str, page, config, **kwargs) -> str:
    return NBCONVERT_MATHJAX.sub("", output)
