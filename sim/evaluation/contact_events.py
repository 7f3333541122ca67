"""Contact events of a run on a one-sided surface (MuJoCo plant): separation, sliding,
sticking and stick-slip, each with its start time [s] and duration [s].

From the per-sample contact log (normal force f_n [N], friction force |f_t| [N], slip speed of
the contact point [m/s]): a sample is *in contact* when f_n > 0; *sticking* when in contact,
the contact point slower than ``slip_tolerance`` and the friction force strictly inside the
Coulomb cone (|f_t| < mu f_n: friction holds it; a frictionless contact never sticks);
*sliding* otherwise in contact. A *separation* is a run of samples out of contact after the
first sample in contact (a start that touches at zero force is not a separation; a run that
never touches is one separation from its start); a
*stick-slip* event is a sticking interval between two sliding intervals (the contact point
stops and starts again while pressed).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in ``mask`` (stop exclusive)."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


#: relative margin of "strictly inside the cone" (on the cone MuJoCo gives |f_t| = mu f_n)
CONE_MARGIN = 1e-3


def contact_events(t: Array, f_n: Array, f_t: Array, slip: Array, mu: float,
                   slip_tolerance: float) -> list[dict[str, Any]]:
    """The events, in time order: ``{"kind", "t", "duration"}`` with kind one of
    ``separation``, ``sliding``, ``sticking``, ``stick_slip``."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    contact = np.asarray(f_n) > 0.0
    s = np.nan_to_num(np.asarray(slip, dtype=float), nan=0.0)
    inside = np.asarray(f_t) < (1.0 - CONE_MARGIN) * mu * np.asarray(f_n)
    sticking = contact & (s <= slip_tolerance) & inside
    sliding = contact & ~sticking
    events: list[dict[str, Any]] = []
    apart = ~contact
    if contact.any():
        apart[: int(np.argmax(contact))] = False  # the approach to the first contact
    for kind, mask in (("separation", apart), ("sliding", sliding), ("sticking", sticking)):
        for a, b in _runs(mask):
            events.append({"kind": kind, "t": float(t[a]), "duration": round((b - a) * dt, 9)})
    slides = _runs(sliding)
    for a, b in _runs(sticking):
        before = any(sb == a for _, sb in slides)
        after = any(sa == b for sa, _ in slides)
        if before and after:
            events.append({"kind": "stick_slip", "t": float(t[a]),
                           "duration": round((b - a) * dt, 9)})
    events.sort(key=lambda e: (e["t"], e["kind"]))
    return events


def contact_summary(t: Array, gap: Array, f_n: Array, f_t: Array, slip: Array, mu: float,
                    slip_tolerance: float) -> dict[str, Any]:
    """Scalar summary (metrics.json): counts and total times of each kind, the first
    separation, the smallest and largest normal force, the deepest penetration."""
    ev = contact_events(t, f_n, f_t, slip, mu, slip_tolerance)
    out: dict[str, Any] = {}
    for kind in ("separation", "sliding", "sticking", "stick_slip"):
        sel = [e for e in ev if e["kind"] == kind]
        out[f"contact_{kind}_count"] = len(sel)
        out[f"contact_{kind}_time_s"] = float(sum(e["duration"] for e in sel))
    seps = [e["t"] for e in ev if e["kind"] == "separation"]
    out["contact_first_separation_s"] = float(seps[0]) if seps else None
    f = np.asarray(f_n, dtype=float)
    out["contact_min_normal_force_n"] = float(f.min()) if f.size else float("nan")
    out["contact_max_normal_force_n"] = float(f.max()) if f.size else float("nan")
    g = np.asarray(gap, dtype=float)
    out["contact_max_penetration_m"] = float(max(-g.min(), 0.0)) if g.size else float("nan")
    return out
