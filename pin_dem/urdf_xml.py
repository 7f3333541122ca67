"""Strict reading of URDF XML, and the ``<pin_dem role=.../>`` marker that tells an SM URDF
from a DEM URDF.

Files pin-dem writes carry a marker element ``<pin_dem role="dem"/>`` (or ``"sm"``) that
Pinocchio and yourdfpy ignore; :func:`check_role` refuses a URDF marked as the other kind.
"""

from __future__ import annotations

import io
import os
import shlex
from pathlib import Path

import yourdfpy
from lxml import etree

from .errors import DuplicateNameError, ModelRoleError, URDFParseError

#: name of the marker element written into every URDF this module writes
MARKER = "pin_dem"


def is_xml(text: str) -> bool:
    """Whether ``text`` is XML (a URDF string) rather than a path."""
    return text.lstrip().startswith("<")


def read_xml(source: str | os.PathLike[str]) -> etree._ElementTree:
    """Strictly parse a URDF path or XML string (no recover mode, no entities).

    Raises:
        URDFParseError: no such file, a directory, unreadable or malformed XML.
    """
    text = str(source)
    if not is_xml(text):
        path = Path(text)
        if path.is_dir():
            raise URDFParseError(text, "is a directory, not a URDF file")
        if not path.exists():
            raise URDFParseError(text, "no such file")
    try:
        handle: str | io.BytesIO = io.BytesIO(text.encode()) if is_xml(text) else text
        # strict well-formedness: on malformed XML yourdfpy falls back to lxml's recover mode
        # and silently drops what it cannot read (a truncated file loses its end-effector
        # offset, for instance)
        tree = etree.parse(handle, etree.XMLParser(recover=False, resolve_entities=False))
    except OSError as exc:
        raise URDFParseError(text, f"cannot be read: {exc.strerror or exc}") from exc
    except Exception as exc:  # lxml syntax errors
        raise URDFParseError("URDF", f"cannot be parsed: {exc}") from exc
    root = tree.getroot()
    if root.tag != "robot":
        raise URDFParseError("URDF", f"root element is <{root.tag}>, not <robot>")
    for tag in ("link", "joint"):
        seen: set[str] = set()
        for element in root.findall(tag):
            name = element.get("name")
            if name in seen:
                raise DuplicateNameError(tag, str(name))
            seen.add(str(name))
    return tree


def urdf_role(source: str | os.PathLike[str]) -> str | None:
    """The role ("dem" or "sm") written in a URDF's ``<pin_dem>`` marker, or None."""
    marker = read_xml(source).getroot().find(MARKER)
    return None if marker is None else marker.get("role")


_ROLE_NAMES = {"sm": "a space-manipulator (SM) URDF", "dem": "a DEM URDF"}


def check_role(source: str | os.PathLike[str], expected: str) -> None:
    """Refuse a URDF marked (``<pin_dem role=.../>``) as the other kind of model than
    ``expected`` ("sm" or "dem"); an unmarked URDF passes.

    Raises:
        ModelRoleError: for a URDF marked as the other kind.
    """
    role = urdf_role(source)
    if role is None or role == expected:
        return
    label = "URDF text" if is_xml(str(source)) else str(source)
    hint = {"dem": "pin-dem dem reads an SM URDF (pin-dem sm maps a DEM back to an SM)",
            "sm": f"pin-dem sm reads a DEM URDF (pin-dem dem {shlex.quote(label)} writes the "
                  "DEM of this SM)"}.get(role, f"expected {_ROLE_NAMES[expected]}")
    raise ModelRoleError(label, f"is marked as {_ROLE_NAMES.get(role, role)} already "
                         f"(<{MARKER} role=\"{role}\"/>); {hint}")


def load_urdf(source: str | os.PathLike[str] | etree._ElementTree) -> yourdfpy.URDF:
    """Parse a URDF file path, XML string or parsed tree with yourdfpy (no meshes, no scene
    graph)."""
    tree = source if isinstance(source, etree._ElementTree) else read_xml(source)
    try:
        handle = io.BytesIO(etree.tostring(tree))
        return yourdfpy.URDF.load(
            handle, build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as exc:  # yourdfpy's own errors mean the same to a user
        raise URDFParseError("URDF", f"cannot be parsed: {exc}") from exc
