"""mkdocs hook: the command-line page shows the parsers' own ``--help`` texts.

``docs/cli.md`` holds the marker ``<!-- cli-help -->``; at build time it is replaced by one
section per subcommand with the text ``sleighsync COMMAND --help`` prints, taken from the
parser itself, so the page cannot drift from the command.
"""

from __future__ import annotations

import os

MARKER = "<!-- cli-help -->"


def _help_texts() -> list[tuple[str, str]]:
    from sleighsync.cli import build_parser

    os.environ.setdefault("COLUMNS", "100")  # argparse wraps to the terminal; a page has none
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "command"]  # the subparsers action
    texts = [("sleighsync", parser.format_help())]
    texts += [(f"sleighsync {name}", p.format_help()) for name, p in sorted(sub.choices.items())]
    return texts


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    if MARKER not in markdown:
        return markdown
    blocks = [f"## `{title}`\n\n```text\n{text.rstrip()}\n```\n" for title, text in _help_texts()]
    return markdown.replace(MARKER, "\n".join(blocks))
