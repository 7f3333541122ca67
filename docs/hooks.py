"""MkDocs hook: the notebooks are executed into their pages in quick mode; the API pages show
the docstrings' Sphinx roles as plain code names.

``PIN_DEM_QUICK=1`` (short runs, few sweep points) unless the environment sets it, so that
``mkdocs build`` takes a minute or two; ``PIN_DEM_QUICK=0 mkdocs build`` renders the full runs.
The notebooks write their figures under ``results/notebooks/`` (git-ignored) and show them
inline: the kernel gets matplotlib's inline backend even where ``MPLBACKEND=Agg`` is set for
the tests.
"""

from __future__ import annotations

import os
import re
from typing import Any

#: Sphinx roles of the docstrings (``:mod:`x```), rendered by mkdocstrings as ``:mod:<code>``
_ROLE = re.compile(r":(?:mod|class|func|meth|attr|data|exc|obj):(<code>)~?")


def on_startup(command: str, dirty: bool, **kwargs: Any) -> None:
    os.environ.setdefault("PIN_DEM_QUICK", "1")
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"


def on_page_content(html: str, **kwargs: Any) -> str:
    """Drop the Sphinx role prefixes of the API pages, keep the code names."""
    return _ROLE.sub(r"\1", html)
