"""A generated block inside a docs page, between two marker comments (the CLI and the
scenario-key references are written this way, and tests compare the block with the source)."""

from __future__ import annotations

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
