"""A generated block inside a docs page, between two marker comments (the CLI and the
scenario-key references are written this way, and tests compare the block with the source)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


def read_block(text: str, begin: str, end: str) -> str | None:
    """The block of ``text`` between the markers ``begin`` and ``end``, or None."""
    if begin not in text or end not in text:
        return None
    return text.split(begin, 1)[1].split(end, 1)[0].strip("\n") + "\n"


def write_block(path: Path, begin: str, end: str, content: str, hint: str) -> None:
    """Replace the block of ``path`` between the markers with ``content``; ``SystemExit``
    naming the markers and ``hint`` (where the block lives) when they are missing."""
    text = path.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{path}: markers {begin!r} ... {end!r} not found ({hint})")
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    path.write_text(f"{head}{begin}\n{content}{end}{tail}")


def page_main(argv: list[str] | None, module: str, what: str, page: str,
              content: Callable[[], str], write_page: Callable[[Path], None]) -> int:
    """The ``python -m <module> [--write PAGE]`` of a generator: print ``content()`` (the
    ``what``), or rewrite its block in PAGE (``page``: the page that holds it)."""
    parser = argparse.ArgumentParser(prog=f"python -m {module}",
                                     description=f"print (or write into a page) the {what}")
    parser.add_argument("--write", metavar="PAGE", help=f"rewrite the block in this file ({page})")
    args = parser.parse_args(argv)
    if args.write:
        write_page(Path(args.write))
    else:
        sys.stdout.write(content())
    return 0
