r"""The worst disturbance searched, and the loop linearised along the reference.

A sinusoid sweep (:mod:`sim.studies.attenuation`) gives an incremental L2 gain per input:
a lower bound on the worst case. Here the input is searched. The disturbance is
parametrised by the term it makes enter the reduced error dynamics (10),
``w = L^T G tau_d`` with ``G = J_bar_aa - M_efau M_efuu^{-1} J_bar_ua`` (the passive rows
eliminated: the map by which a joint torque reaches the constrained, tangential dynamics of
the DEM), piecewise constant over ``segment`` control periods:

.. math::
    \tau_d(t) = G_{ref}(t)^+ \, w_j, \qquad t \in [j\,\Delta, (j+1)\,\Delta)

(``G_ref^+`` the minimum-norm torque, on the nominal model along the undisturbed run), and
the ratio ``g^2(w; beta) = int |Delta s~|_Q^2 + |k0 Delta s~2|_R^2 dt / int |w|^2 dt`` (``w``
measured on the disturbed state) is maximised on a sphere ``||w||_2 = const`` by projected
gradient ascent, its gradient the adjoint of the whole run on the compiled CasADi loop
(:func:`sim.loop.compiled.period.build_period` with a disturbance input, ``mapaccum`` over the
run, reverse mode).

**The weighting family.** ``weights_from_gains`` gives the same (p, k0) for every
``R = beta I``, beta in (0, gamma^2), with ``Q = k0^2 beta (1 - beta / gamma^2) diag(1, p^2)``
in Chen's coordinates, so ``z^2(beta) = beta (1 - beta/gamma^2) a + beta b`` with
``a = k0^2 int (Delta s~2 - p Delta s~1)^2 + p^2 Delta s~1^2`` and ``b = k0^2 int Delta s~2^2``:
a concave quadratic in beta, its supremum over the family in closed form (``beta* =
gamma^2 (a + b) / (2 a)``, at the edge beta -> gamma^2 when b >= a, where z^2 -> gamma^2 b).
The search over the family ascends the supremum (Danskin: its gradient is the one at beta*).

**The linearised loop.** Along the undisturbed run the period is linearised
(``x~_{k+1} = A_k x~_k + B_k d_k``, ``Delta s~_k = C_k x~_k``) and the induced L2 norm of
``w -> z`` over the run's horizon is the largest singular value of that time-varying
operator on the search's own parametrisation (its responses to every segment input in one
forward recursion, then a symmetric eigenproblem per beta). A frozen
(time-invariant) linearisation has no finite H-infinity norm here: the weights Theta, the
amplitude state and the passive angle give eigenvalues on the unit circle (and one at
1.0003, a slow drift), so the finite-horizon operator norm is the H-infinity norm this loop
has. The same operator with ``tau_d`` along the null direction of ``L^T G`` (``w = 0``)
gives ``null_direction_gain``: the response to a disturbance the reduced model says does not
enter (the paper-literal law reacts to the contact force through its uncoupled input map,
so it does), per [N m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.sim.loop.compiled.cache import build_period
from pin_dem.sim.loop.compiled.loop import CompiledLoop
from pin_dem.sim.loop.compiled.period import Layout
from pin_dem.sim.setup.build import Setup, build
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.studies.hinf_norm import hinf_norm


def z2_over_family(a: float, b: float, gamma: float) -> tuple[float, float]:
    """(sup over beta in (0, gamma^2) of z^2(beta), beta*) (module doc)."""
    g2 = gamma**2
    if a <= 0 or b >= a:
        return g2 * b, g2
    return g2 * (a + b) ** 2 / (4.0 * a), g2 * (a + b) / (2.0 * a)


def z2_at(a: float, b: float, gamma: float, beta: float) -> float:
    """z^2(beta) = beta (1 - beta / gamma^2) a + beta b."""
    return beta * (1.0 - beta / gamma**2) * a + beta * b


@dataclass
class WorstCaseProblem:
    """A scenario's run (its disturbance switched off) with a joint disturbance input."""

    setup: Setup
    F: Any
    layout: Layout
    N: int  # periods
    dt: float
    segment: int
    x0: np.ndarray
    X0: np.ndarray  # (nx, N + 1) undisturbed states
    Y0: np.ndarray  # (ny, N) undisturbed log rows
    H: np.ndarray  # (N, r, n) w = H tau_d along the undisturbed run
    entering: np.ndarray  # (N, n, r) G_ref^+
    null: np.ndarray  # (N, n, n - r) unit null directions of H

    @classmethod
    def build(cls, sc: Scenario, segment: int = 10) -> WorstCaseProblem:
        sc = sc.replace(disturbance={"kind": "none"})
        setup = build(sc)
        F, lay = build_period(setup, verbose=False, disturbance_input=True)
        loop = CompiledLoop.build(setup)
        N = int(round(sc.sim.duration / sc.sim.dt_control))
        x0 = loop.x0()
        n = lay.n
        zero = np.zeros((n, N))
        run = F.mapaccum("run", N, [0], [0])
        s = np.arange(N, dtype=float) * sc.sim.substeps
        X, Y = run(x0, s, np.zeros((F.size1_in(2), N)), zero)
        X0 = np.hstack([x0[:, None], np.asarray(X)])
        Y0 = np.asarray(Y)
        x, sk, d = ca.SX.sym("x", lay.nx), ca.SX.sym("s"), ca.SX.sym("d", n)
        _, y = F(x, sk, ca.SX.zeros(F.size1_in(2)), d)
        Hf = ca.Function("H", [x, sk], [ca.jacobian(y[lay.slices()["w_coupled"]], d)])
        Hm = np.asarray(Hf.map(N)(X0[:, :N], s[None, :]))  # (r, n N)
        r = Hm.shape[0]
        H = Hm.reshape(r, N, n).transpose(1, 0, 2)
        ent = np.linalg.pinv(H)  # (N, n, r)
        _, _, Vt = np.linalg.svd(H)  # rows r: of Vt span the null space
        null = Vt[:, r:, :].transpose(0, 2, 1)
        return cls(setup, F, lay, N, sc.sim.dt_control, int(segment), x0, X0, Y0, H, ent,
                   null)

    def valid(self, Y: np.ndarray) -> bool:
        """Whether :func:`sim.loop.run.simulate` would finish the run of these log rows (ny, N):
        finite, the plant's task Jacobian above ``sim.min_hadamard``, the nominal one above
        its singular tolerance. The search keeps to such runs: past them no gain is
        claimed."""
        sl, sc = self.layout.slices(), self.setup.scenario
        return bool(np.isfinite(Y).all()
                    and Y[sl["ratio"]].min() >= sc.sim.min_hadamard
                    and Y[sl["ratio_nominal"]].min() >= self.setup.nominal.singular_tol)

    @property
    def K(self) -> int:
        """Number of segments."""
        return -(-self.N // self.segment)

    def expand(self, c: Any, basis: np.ndarray) -> Any:
        """tau_d (n, N) from the segment parameters c (q, K) and a basis (N, n, q)."""
        idx = np.minimum(np.arange(self.N) // self.segment, self.K - 1)
        E = np.zeros((self.K, self.N))
        E[idx, np.arange(self.N)] = 1.0
        ce = ca.mtimes(c, ca.DM(E)) if isinstance(c, ca.MX) else np.asarray(c) @ E
        rows = []
        for j in range(basis.shape[1]):
            acc: Any = 0
            for i in range(basis.shape[2]):
                acc = acc + ce[i, :] * (ca.DM(basis[:, j, i]).T if isinstance(c, ca.MX)
                                        else basis[:, j, i])
            rows.append(acc)
        return ca.vertcat(*rows) if isinstance(c, ca.MX) else np.vstack(rows)

    def _terms(self, tau: Any) -> tuple[Any, ...]:
        """(a, b, W, Y) of the module doc for a disturbance sequence (n, N)."""
        sc = self.setup.scenario
        c, r = sc.controller, self.setup.constraint.r
        run = self.F.mapaccum("run", self.N, [0], [0])
        s = np.arange(self.N, dtype=float) * sc.sim.substeps
        _, Y = run(self.x0, s, np.zeros((self.F.size1_in(2), self.N)), tau)
        sl = self.layout.slices()
        ds = Y[sl["s_tilde"], :] - ca.DM(self.Y0[sl["s_tilde"], :])
        s1, s2 = ds[:r, :], ds[r:, :]
        k2 = c.k0**2 * self.dt
        a = k2 * (ca.sumsqr(s2 - c.p * s1) + c.p**2 * ca.sumsqr(s1))
        b = k2 * ca.sumsqr(s2)
        W = self.dt * ca.sumsqr(Y[sl["w_coupled"], :])
        return a, b, W, Y

    def functions(self) -> tuple[Any, Any]:
        """(value(c) -> (a, b, W, Y), gradient(c, beta) -> d g^2 / dc) on the entering
        parametrisation."""
        r = self.setup.constraint.r
        c = ca.MX.sym("c", r, self.K)
        beta = ca.MX.sym("beta")
        a, b, W, Y = self._terms(self.expand(c, self.entering))
        g2 = self.setup.scenario.controller.gamma**2
        obj = (beta * (1 - beta / g2) * a + beta * b) / W
        return (ca.Function("value", [c], [a, b, W, Y]),
                ca.Function("grad", [c, beta], [ca.gradient(obj, c)]))


def search(prob: WorstCaseProblem, c0: np.ndarray, beta: float | None, iterations: int,
           fns: tuple[Any, Any] | None = None) -> dict[str, Any]:
    """Projected gradient ascent of g^2 on the sphere ||c|| = ||c0|| (``beta`` None: the
    supremum over the weighting family), over runs :meth:`WorstCaseProblem.valid` accepts
    (a step to a run that would not finish is refused, as one that lowers the gain).
    Returns the best input, its gain and the gain after each iteration."""
    value, grad = fns if fns is not None else prob.functions()
    gamma = prob.setup.scenario.controller.gamma

    def gain2(c: np.ndarray) -> tuple[float, float, Any]:
        out = [np.asarray(v) for v in value(c)]
        a, b, W, Y = float(out[0].item()), float(out[1].item()), float(out[2].item()), out[3]
        if not (np.isfinite(a) and np.isfinite(b) and W > 0 and prob.valid(Y)):
            return -np.inf, 0.0, Y
        if beta is None:
            z2, bs = z2_over_family(a, b, gamma)
        else:
            z2, bs = z2_at(a, b, gamma, beta), beta
        return float(z2 / W), bs, Y

    radius = float(np.linalg.norm(c0))
    c, (f, bs, Y) = c0, gain2(c0)
    history = [float(np.sqrt(max(f, 0.0)))]
    eta = 0.3
    for _ in range(iterations):
        g = np.asarray(grad(c, min(bs, gamma**2 * (1 - 1e-12))))
        gn = float(np.linalg.norm(g))
        if not np.isfinite(gn) or gn == 0:
            break
        for _ in range(4):  # backtracking on the sphere
            cn = c + eta * radius * g / gn
            cn *= radius / np.linalg.norm(cn)
            fn, bn, Yn = gain2(cn)
            if fn > f:
                c, f, bs, Y = cn, fn, bn, Yn
                eta *= 1.5
                break
            eta *= 0.4
        history.append(float(np.sqrt(max(f, 0.0))))
    return {"gain": float(np.sqrt(max(f, 0.0))), "beta": float(bs), "c": c, "Y": Y,
            "history": history}


def linearisation(prob: WorstCaseProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (N, nx, nx), B (N, nx, n), C (N, 2r, nx)) of the period along the undisturbed run
    (``C``: s~ at the sample)."""
    lay, F, N = prob.layout, prob.F, prob.N
    x, sk, d = ca.SX.sym("x", lay.nx), ca.SX.sym("s"), ca.SX.sym("d", lay.n)
    xn, y = F(x, sk, ca.SX.zeros(F.size1_in(2)), d)
    st = y[lay.slices()["s_tilde"]]
    J = ca.Function("J", [x, sk, d], [ca.jacobian(xn, x), ca.jacobian(xn, d),
                                      ca.jacobian(st, x)]).map(N)
    s = np.arange(N, dtype=float) * prob.setup.scenario.sim.substeps
    A, B, C = (np.asarray(m) for m in J(prob.X0[:, :N], s[None, :], np.zeros((lay.n, N))))

    def split(M: np.ndarray) -> np.ndarray:
        return M.reshape(M.shape[0], N, -1).transpose(1, 0, 2)

    return split(A), split(B), split(C)


def responses(prob: WorstCaseProblem, lin: tuple[np.ndarray, ...],
              basis: np.ndarray) -> np.ndarray:
    """Delta s~ of the linearised run (N, 2r, q K) to each unit segment input (column
    ``i K + j``: coordinate i of the basis (N, n, q) over segment j), all in one forward
    recursion."""
    A, B, C = lin
    N, q, K, seg = prob.N, basis.shape[2], prob.K, prob.segment
    Bb = np.einsum("kxn,knq->kxq", B, basis)
    X = np.zeros((A.shape[1], q * K))
    out = np.empty((N, C.shape[1], q * K))
    cols = np.arange(q) * K
    for k in range(N):
        out[k] = C[k] @ X
        X = A[k] @ X
        X[:, cols + min(k // seg, K - 1)] += Bb[k]
    return out


def linearised_gains(prob: WorstCaseProblem, lin: tuple[np.ndarray, ...], basis: np.ndarray,
                     betas: tuple[float, ...]) -> list[tuple[float, np.ndarray]]:
    """Per beta: the induced L2 gain of the linearised run from the segment inputs of a
    basis (N, n, q) to z (the entering basis: from w), and its worst input (q, K): the top
    eigenpair of ``D^{-1/2} Z^T W_z Z D^{-1/2}`` (``D`` the length of each segment)."""
    sc = prob.setup.scenario
    c, r, gamma, dt = sc.controller, prob.setup.constraint.r, sc.controller.gamma, prob.dt
    q, K = basis.shape[2], prob.K
    Z = responses(prob, lin, basis)
    counts = np.bincount(np.minimum(np.arange(prob.N) // prob.segment, K - 1), minlength=K)
    d = np.tile(counts * dt, q) ** -0.5
    I, O = np.eye(r), np.zeros((r, r))
    Ma = np.block([[-c.p * I, I], [c.p * I, O]])  # [s2 - p s1; p s1]
    Pa = np.einsum("kzi,zy,kyj->ij", Z, Ma.T @ Ma, Z) * (c.k0**2 * dt)
    Pb = np.einsum("kzi,kzj->ij", Z[:, r:], Z[:, r:]) * (c.k0**2 * dt)
    results = []
    for beta in betas:
        P = beta * (1 - beta / gamma**2) * Pa + beta * Pb
        vals, vecs = np.linalg.eigh(d[:, None] * P * d[None, :])
        results.append((float(np.sqrt(max(vals[-1], 0.0))), (d * vecs[:, -1]).reshape(q, K)))
    return results


def _z_weight(prob: WorstCaseProblem, beta: float) -> np.ndarray:
    """W_z (2r, 2r) with z^2(beta) = k0^2 [beta (1 - beta/gamma^2) |Ma ds|^2 + beta |ds2|^2]
    per sample (``Delta s~`` = ds, ``Ma ds = [ds2 - p ds1; p ds1]``)."""
    c, r = prob.setup.scenario.controller, prob.setup.constraint.r
    I, O = np.eye(r), np.zeros((r, r))
    Ma = np.block([[-c.p * I, I], [c.p * I, O]])
    E2 = np.block([[O, O], [O, I]])
    return c.k0**2 * (beta * (1 - beta / c.gamma**2) * Ma.T @ Ma + beta * E2)


def frozen_hinf(prob: WorstCaseProblem, lin: tuple[np.ndarray, ...], k: int,
                betas: tuple[float, ...]) -> list[float]:
    """Per beta: the H-infinity norm w -> z of the loop frozen at sample ``k`` (time-invariant
    at that sample's A, B G_ref^+, W_z^{1/2} C; :func:`sim.studies.hinf_norm.hinf_norm`).
    At the start (k = 0) the reference is at rest, so that is the loop's linearisation at an
    equilibrium; later samples carry the slow drift (an eigenvalue 1.0003) and have none."""
    A, B, C = lin
    out = []
    for beta in betas:
        w, V = np.linalg.eigh(_z_weight(prob, beta))
        Wh = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
        out.append(hinf_norm(A[k], B[k] @ prob.entering[k], Wh @ C[k]))
    return out
