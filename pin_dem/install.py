"""How to install an optional extra, in the form that works where pin_dem runs."""

from __future__ import annotations


def install_hint(extra: str) -> str:
    """The pip command that installs the extra ``extra`` (``mujoco``, ``viz``, ``fast``, ...):
    ``pip install -e "<checkout>[extra]"`` when pin_dem runs from a source checkout,
    ``pip install "pin-dem[extra]"`` in an installed wheel."""
    from .examples import source_urdf_dir

    urdf = source_urdf_dir()
    if urdf is not None:
        return f'pip install -e "{urdf.parent}[{extra}]"'
    return f'pip install "pin-dem[{extra}]"'
