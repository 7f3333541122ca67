"""MkDocs hook: the notebooks are executed into their pages in quick mode.

``PIN_DEM_QUICK=1`` (short runs, few sweep points) unless the environment sets it, so that
``mkdocs build`` takes a minute or two; ``PIN_DEM_QUICK=0 mkdocs build`` renders the full runs.
The notebooks write their figures under ``results/notebooks/`` (git-ignored) and show them
inline: the kernel gets matplotlib's inline backend even where ``MPLBACKEND=Agg`` is set for
the tests.
"""

from __future__ import annotations

import os
from typing import Any


def on_startup(command: str, dirty: bool, **kwargs: Any) -> None:
    os.environ.setdefault("PIN_DEM_QUICK", "1")
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
