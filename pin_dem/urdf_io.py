"""URDF <-> :class:`~pin_dem.description.Chain`, through yourdfpy.

Reading validates what Pinocchio would accept silently: the tree must be a serial chain of
revolute (or continuous) joints, link and joint names unique, masses positive, inertias
positive definite and physically realisable. Fixed joints are merged into their parent body
(parallel-axis theorem); a link with mass and zero inertia is a point mass; a link with
neither only carries a frame.

The end-effector is a link fixed below the last moving body: by default the unique leaf of
that rigid cluster (when there are several, the unique massless one), or the one named by
``ee``, with an optional offset in that link's frame. Its mass, if any, is merged into the
last body; its frame is the end-effector frame.

Files written here carry a marker element ``<pin_dem role="dem"/>`` (or ``"sm"``) that
Pinocchio and yourdfpy ignore, so that a DEM loader can tell an SM URDF from a DEM URDF.

This module is the public face (:func:`chain_from_urdf`, and every name below importable from
here); the work is done by role in :mod:`pin_dem.urdf_xml` (strict XML, the role marker),
:mod:`pin_dem.urdf_read` (URDF -> chain, the checks), :mod:`pin_dem.urdf_hints` (the error
messages that suggest a ``--lock``) and :mod:`pin_dem.urdf_write` (chain -> URDF).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from numpy.typing import ArrayLike

from .description import Chain
from .errors import (
    BranchingTreeError,
    EndEffectorError,
    MimicJointError,
    UnsupportedJointError,
)
from .lock import lock_joints
from .urdf_hints import with_hint
from .urdf_read import read_chain
from .urdf_write import chain_to_urdf as chain_to_urdf
from .urdf_write import xml_comment_text as xml_comment_text
from .urdf_xml import MARKER as MARKER
from .urdf_xml import check_role as check_role
from .urdf_xml import load_urdf as load_urdf
from .urdf_xml import read_xml as read_xml
from .urdf_xml import urdf_role as urdf_role


def chain_from_urdf(source: str | os.PathLike[str], ee: str | None = None,
                    ee_offset: ArrayLike | None = None,
                    lock: Mapping[str, float] | None = None) -> Chain:
    """Read a serial chain from a URDF file path or XML string.

    Args:
        source: URDF path or XML text.
        ee: name of the end-effector link: any link (with or without mass) rigidly attached
            to the last moving body, or that body itself. By default the unique leaf link of
            that rigid cluster, or when there are several the unique massless one.
        ee_offset: (3,) end-effector offset in the ``ee`` link's frame [m] (default zero).
        lock: joints fixed before anything else, name -> value [rad or m] (see
            :mod:`pin_dem.lock`): grippers, fingers and tools then hang off the last moving
            body.

    Raises:
        InvalidModelError: or one of its subclasses (URDFParseError, DuplicateNameError,
            KinematicLoopError, BranchingTreeError, UnsupportedJointError, MimicJointError,
            LockError, InvalidInertiaError, EndEffectorError). A joint type, a mimic joint or
            a branch that locking would remove names the working ``--lock`` options
            (``exc.suggested_lock``).
    """
    tree = read_xml(source)
    lock = dict(lock or {})
    locked = lock_joints(tree, lock)
    try:
        return read_chain(locked, ee, ee_offset)
    except (UnsupportedJointError, MimicJointError, BranchingTreeError, EndEffectorError) as exc:
        hinted = with_hint(exc, tree, locked, lock, ee, ee_offset)
        if hinted is exc:
            raise
        raise hinted from None
