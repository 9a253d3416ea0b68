"""Multiple shooting for the horizontally uniform slab (Sec. 3, Fig. solnv).

With ``d/dx = 0`` Eq. discretemaster is ``vz_n dP_n/dz = R_n(P)``; the
lateral (``vz = 0``) densities of the horizontal star obey ``R_l = 0``,
linear in ``P_l``, and are eliminated.  The remaining ``N`` densities
``y`` (4 or 6) solve ``y' = f(y)`` with the entering densities given at
``z = 0`` and ``z = d`` (or, for data symmetric under a reflection
``z -> d - z``, the mirror condition at the mid-plane of the half slab).

Method
------
Multiple shooting: node states ``s_j`` at ``z_j``; on every segment the
flow ``Phi_j(s_j)`` and its Jacobian (variational equations) are
integrated by the 8th-order Dormand-Prince formula with a fixed number of
equal steps, all segments at once (vectorised); Newton's method on the
continuity conditions ``Phi_j(s_j) = s_{j+1}`` and the boundary
conditions, with a sparse LU factorisation (partial pivoting) of the
block-bidiagonal system.  The segment lengths follow the local rate
``r = max |eig f'(y)|`` (growth ``e^8`` per segment at most), so boundary
layers of width ``1/r`` are resolved and slowly varying stretches take
long segments.  The solution is reached by a homotopy in the entering
densities from the isotropic fixed point ``P = 1`` (exact at every
depth), at a moderate depth first.

Deep slabs: the invariants ``sigma_zz``, ``sigma_xz`` are linear in ``y``
and their weights ``W`` are left null vectors of ``f'``; the fixed set
``P_n = exp(u vz_n + v vx_n)`` (Eq. F of :mod:`dfcn.fixed`) is
two-dimensional.  When the interior of a slab sits on a hyperbolic fixed
point ``F`` (two zero eigenvalues, the others off the imaginary axis), the
middle of the slab is replaced by ``F`` itself: the top layer ``[0, L1]``
ends with ``W (y - F) = 0`` and no component along the left eigenvectors of
the growing modes, the bottom layer ``[d - L2, d]`` starts with
``W (y - F) = 0`` and no decaying component; ``(u, v)`` are two more
unknowns.  ``L1, L2`` are chosen so that the neglected modes are below
``1e-18`` relative; the cost is then independent of ``d``.

Accuracy contract
-----------------
The returned profile is the solve with ``2 n`` Runge-Kutta steps per
segment; ``error`` is the largest componentwise difference (relative to
``max(|P_n(z)|, 1e-12 max|P|)``) from the solve with ``n`` steps on the same
nodes, evaluated at the returned depths, plus ``100 eps``.  For an 8th
order formula this is about ``2^8`` times the error of the returned
profile; ``n`` is doubled until it is ``<= tol``.  Added to it: the
rounding error amplified by the discrete problem's conditioning (one
solve of the Newton system with random ``8 eps |x|`` residuals), and the
sensitivity ``4 eps d |y'| / |y|`` to the rounding of the float depth
itself, which no solver removes (in the layers of a slab of depth 1e4 it
can exceed ``tol = 1e-10``; only the first two are held to ``tol``).  Thin slabs
(``d r < 1e-8``) use the two-term expansion about the entering data,
whose error is bounded by ``(d r)^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sparse
import scipy.sparse.linalg as spla
from scipy.integrate._ivp import dop853_coefficients as _dop

from ._floats import EPS

__all__ = ["Reduced", "Spec", "solve_shooting", "fixed_spectrum", "SlabConvergenceError"]

_NS = _dop.N_STAGES
_A = np.array(_dop.A[:_NS, :_NS])
_B = np.array(_dop.B)
_GROWTH = 1.0           # ln of the largest growth over one segment
_MAX_SEGMENTS = 40000
_PROBE_DEPTH = 16.0     # first (full-interval) solve of a deeper slab
_TAIL = math.log(1e18)  # neglected modes of a split solve: < 1e-18
_THIN = 1e-8            # d r below it: two-term expansion
_NORM_SHARE = 3.0


class SlabConvergenceError(RuntimeError):
    """The numerical slab did not converge; the message says how far."""


class Reduced:
    """``y' = f(y)`` for the non-lateral densities of a star."""

    def __init__(self, star, fusion):
        vz, vx = star.vz, star.vx
        self.star, self.fusion = star, fusion
        self.act = np.flatnonzero(vz != 0.0)
        self.lat = np.array(star.lateral, dtype=int)
        self.N = self.act.size
        self.inv_vz = 1.0 / vz[self.act]
        pos = {int(n): i for i, n in enumerate(self.act)}
        self.pos = pos
        self.top = np.array([pos[n] for n in star.top])
        self.bot = np.array([pos[n] for n in star.bottom])
        self.W = np.stack([vz[self.act] ** 2, (vx * vz)[self.act]])
        self.vz, self.vx = vz[self.act], vx[self.act]
        n = np.arange(6)
        self._p1, self._m1 = (n + 1) % 6, (n - 1) % 6
        self._p2, self._m2 = (n + 2) % 6, (n - 2) % 6
        self._d0, self._dp1, self._dm1 = 7 * n, 6 * n + self._p1, \
            6 * n + self._m1
        self._dp2, self._dm2 = 6 * n + self._p2, 6 * n + self._m2

    def full(self, y):
        """All six densities ``(..., 6)`` from ``y`` ``(..., N)``."""
        if not self.lat.size:
            return y
        P = np.zeros(y.shape[:-1] + (6,))
        P[..., self.act] = y
        for l in self.lat:
            up, dn = P[..., (l + 1) % 6], P[..., (l - 1) % 6]
            if self.fusion:
                P[..., l] = (up + dn + up * dn) / (
                    1.0 + P[..., (l + 2) % 6] + P[..., (l - 2) % 6])
            else:
                P[..., l] = up + dn
        return P

    def _R(self, P):
        p1, m1 = P[..., self._p1], P[..., self._m1]
        R = p1 + m1 - P
        if self.fusion:
            R += p1 * m1 - P * (P[..., self._p2] + P[..., self._m2])
        return R

    def rhs(self, y):
        return self._R(self.full(y))[..., self.act] * self.inv_vz

    def rhs_jac(self, y):
        """``f(y)`` and ``f'(y)`` (shape ``(..., N, N)``)."""
        P = self.full(y)
        p1, m1 = P[..., self._p1], P[..., self._m1]
        sh = P.shape[:-1]
        J = np.zeros(sh + (36,))
        if self.fusion:
            p2, m2 = P[..., self._p2], P[..., self._m2]
            R = p1 + m1 - P + p1 * m1 - P * (p2 + m2)
            J[..., self._d0] = -1.0 - (p2 + m2)
            J[..., self._dp1] = 1.0 + m1
            J[..., self._dm1] = 1.0 + p1
            J[..., self._dp2] = -P
            J[..., self._dm2] = -P
        else:
            R = p1 + m1 - P
            J[..., self._d0] = -1.0
            J[..., self._dp1] = 1.0
            J[..., self._dm1] = 1.0
        J = J.reshape(sh + (6, 6))
        f = R[..., self.act] * self.inv_vz
        if not self.lat.size:
            return f, J * self.inv_vz[:, None]
        D = np.zeros(sh + (6, self.N))
        D[..., self.act, np.arange(self.N)] = 1.0
        for l in self.lat:
            lp1, lm1, lp2, lm2 = (l + 1) % 6, (l - 1) % 6, (l + 2) % 6, \
                (l - 2) % 6
            if self.fusion:
                den = 1.0 + P[..., lp2] + P[..., lm2]
                D[..., l, self.pos[lp1]] = (1.0 + P[..., lm1]) / den
                D[..., l, self.pos[lm1]] = (1.0 + P[..., lp1]) / den
                D[..., l, self.pos[lp2]] = -P[..., l] / den
                D[..., l, self.pos[lm2]] = -P[..., l] / den
            else:
                D[..., l, self.pos[lp1]] = 1.0
                D[..., l, self.pos[lm1]] = 1.0
        Jf = np.matmul(J[..., self.act, :], D) * self.inv_vz[:, None]
        return f, Jf

    def fixed(self, uv):
        """Fixed point ``y = exp(u vz + v vx)`` and ``dy/d(u, v)``."""
        y = np.exp(uv[0] * self.vz + uv[1] * self.vx)
        return y, np.stack([y * self.vz, y * self.vx], axis=-1)


# ---------------------------------------------------------------------------
# Vectorised Dormand-Prince steps
# ---------------------------------------------------------------------------

def _flow(sys, y0, length, nsteps, jac):
    """``Phi(y0)`` over ``length`` (one per row) in ``nsteps`` equal steps,
    and its Jacobian when ``jac``."""
    h = (length / nsteps)[:, None]
    y = np.array(y0, dtype=float)
    M, N = y.shape
    Y = np.broadcast_to(np.eye(N), (M, N, N)).copy() if jac else None
    K = np.empty((_NS, M * N))
    KY = np.empty((_NS, M * N * N)) if jac else None
    hY = h[:, :, None]
    with np.errstate(all="ignore"):
        for _ in range(nsteps):
            for s in range(_NS):
                if s:
                    a = _A[s, :s]
                    ys = y + h * (a @ K[:s]).reshape(M, N)
                else:
                    ys = y
                if jac:
                    f, J = sys.rhs_jac(ys)
                    Ys = Y if not s else Y + hY * (a @ KY[:s]).reshape(
                        M, N, N)
                    KY[s] = np.matmul(J, Ys).ravel()
                else:
                    f = sys.rhs(ys)
                K[s] = f.ravel()
            y = y + h * (_B @ K).reshape(M, N)
            if jac:
                Y = Y + hY * (_B @ KY).reshape(M, N, N)
    return y, Y


def _rate(sys, y):
    """Local rate per row: the spectral radius of ``f'(y)`` (growth of the
    transfer matrix), a third of its norm (non-normal transients) and
    ``4 |f| / |y|`` (how fast ``y`` varies), whichever is largest."""
    f, J = sys.rhs_jac(y)
    with np.errstate(all="ignore"):
        r = np.max(np.abs(np.linalg.eigvals(J)), axis=-1)
        r = np.maximum(r, np.max(np.sum(np.abs(J), axis=-1), axis=-1)
                       / _NORM_SHARE)
        r = np.maximum(r, 4.0 * np.max(np.abs(f), axis=-1)
                       / (np.max(np.abs(y), axis=-1) + 1e-300))
    return np.where(np.isfinite(r), np.maximum(r, 1e-3), 1e3)


# ---------------------------------------------------------------------------
# One piece of multiple shooting and the assembled problem
# ---------------------------------------------------------------------------

@dataclass
class _Piece:
    z: np.ndarray           # nodes, local coordinate from 0 to length
    s: np.ndarray           # node states (m + 1, N)
    start: tuple            # ("data", rows, values) or ("fixed", C)
    end: tuple              # ("data", rows, values), ("mirror", rows), ("fixed", C)


class _Problem:
    """Pieces (one, or the two layers of a split solve) and ``(u, v)``."""

    def __init__(self, sys, pieces, split, uv=None):
        self.sys, self.pieces, self.split = sys, pieces, split
        self.uv = None if uv is None else np.array(uv, dtype=float)

    # unknowns <-> vector
    def pack(self):
        parts = [p.s.ravel() for p in self.pieces]
        if self.split:
            parts.append(self.uv)
        return np.concatenate(parts)

    def unpack(self, x):
        i = 0
        for p in self.pieces:
            k = p.s.size
            p.s = x[i:i + k].reshape(p.s.shape)
            i += k
        if self.split:
            self.uv = x[i:i + 2].copy()

    def data_entries(self):
        """Positions in the unknowns of the entering densities at a face."""
        out, c0 = [], 0
        for p in self.pieces:
            N = p.s.shape[1]
            if p.start[0] == "data":
                out.append(c0 + p.start[1])
            if p.end[0] == "data":
                out.append(c0 + (p.z.size - 1) * N + p.end[1])
            c0 += p.s.size
        return np.concatenate(out) if out else np.zeros(0, dtype=int)

    def size(self):
        return sum(p.s.size for p in self.pieces) + (2 if self.split else 0)

    def residual_jacobian(self, nsteps, jac=True):
        sys, N = self.sys, self.sys.N
        rows, cols, vals, res = [], [], [], []
        r0 = 0
        c0 = 0
        uvc = self.size() - 2
        if self.split:
            F, dF = sys.fixed(self.uv)
        for p in self.pieces:
            m = p.z.size - 1
            L = np.diff(p.z)
            y1, Y = _flow(sys, p.s[:-1], L, nsteps, jac)
            res.append((y1 - p.s[1:]).ravel())
            if jac:
                # block (j, j) = Y_j, block (j, j+1) = -I
                jj, ii, kk = np.meshgrid(np.arange(m), np.arange(N),
                                         np.arange(N), indexing="ij")
                rows.append((r0 + jj * N + ii).ravel())
                cols.append((c0 + jj * N + kk).ravel())
                vals.append(Y.ravel())
                e = np.arange(m * N)
                rows.append(r0 + e)
                cols.append(c0 + N + e)
                vals.append(-np.ones(m * N))
            r0 += m * N
            for kind, where in ((p.start, 0), (p.end, m)):
                col = c0 + where * N
                st = p.s[where]
                tag = kind[0]
                if tag == "data":
                    idx, v = kind[1], kind[2]
                    res.append(st[idx] - v)
                    k = idx.size
                    if jac:
                        rows.append(r0 + np.arange(k))
                        cols.append(col + idx)
                        vals.append(np.ones(k))
                elif tag == "mirror":
                    a, b = kind[1], kind[2]
                    res.append(st[a] - st[b])
                    k = a.size
                    if jac:
                        rows += [r0 + np.arange(k)] * 2
                        cols += [col + a, col + b]
                        vals += [np.ones(k), -np.ones(k)]
                else:                                   # fixed: C (y - F)
                    C = kind[1]
                    res.append(C @ (st - F))
                    k = C.shape[0]
                    if jac:
                        rr = r0 + np.repeat(np.arange(k), N)
                        rows.append(rr)
                        cols.append(col + np.tile(np.arange(N), k))
                        vals.append(C.ravel())
                        G = -(C @ dF)
                        rows.append(r0 + np.repeat(np.arange(k), 2))
                        cols.append(uvc + np.tile(np.arange(2), k))
                        vals.append(G.ravel())
                r0 += k
            c0 += p.s.size
        res = np.concatenate(res)
        if not jac:
            return res, None
        n = self.size()
        if r0 != n:
            raise SlabConvergenceError(f"{r0} conditions for {n} unknowns")
        A = sparse.csc_matrix((np.concatenate(vals),
                               (np.concatenate(rows), np.concatenate(cols))),
                              shape=(n, n))
        return res, A

    def evaluate(self, piece, zloc, nsteps):
        """States at local depths ``zloc`` of a piece (dense output)."""
        p = self.pieces[piece]
        j = np.clip(np.searchsorted(p.z, zloc, side="right") - 1, 0,
                    p.z.size - 2)
        dz = zloc - p.z[j]
        y, _ = _flow(self.sys, p.s[j], dz, nsteps, False)
        exact = dz == 0.0
        y[exact] = p.s[j[exact]]
        return y


def _newton(prob, nsteps, *, maxiter=40, xtol=1e-12, min_step=1e-4):
    """Damped Newton; returns the number of iterations or raises."""
    x = prob.pack()
    res, A = prob.residual_jacobian(nsteps)
    norm = _norm(res, x)
    for it in range(maxiter):
        if not np.all(np.isfinite(res)):
            raise SlabConvergenceError("non-finite residual")
        try:
            with np.errstate(all="ignore"):
                dx = spla.spsolve(A, -res)
        except Exception as exc:            # pragma: no cover - singular
            raise SlabConvergenceError(f"singular Newton system ({exc})") from None
        if not np.all(np.isfinite(dx)):
            raise SlabConvergenceError("singular Newton system")
        step = 1.0
        while True:
            xt = x + step * dx
            prob.unpack(xt)
            rt, At = prob.residual_jacobian(nsteps)
            nt = _norm(rt, xt)
            if np.all(np.isfinite(rt)) and (nt < norm or nt <= 1e-14):
                break
            if norm <= 1e-11:           # at rounding: nothing to gain
                prob.unpack(x)
                return it + 1
            step *= 0.5
            if step < min_step:
                prob.unpack(x)
                raise SlabConvergenceError(
                    f"Newton stalled at residual {norm:.3g}")
        small = np.max(np.abs(step * dx) / (np.abs(xt) + 1e-300 + 1e-12 *
                                            np.max(np.abs(xt))))
        x, res, A, norm = xt, rt, At, nt
        if small <= xtol or norm <= 1e-14:
            return it + 1
    raise SlabConvergenceError(f"Newton did not converge in {maxiter} iterations "
                          f"(residual {norm:.3g})")


def _norm(res, x):
    scale = 1.0 + np.max(np.abs(x))
    return float(np.max(np.abs(res))) / scale if res.size else 0.0


# ---------------------------------------------------------------------------
# Meshes
# ---------------------------------------------------------------------------

def _mesh(length, zs, rates, fine=1.0):
    """Nodes on ``[0, length]``: spacing ``_GROWTH / (fine r)`` with ``r`` the
    larger of the rates at the neighbouring old nodes ``zs``."""
    out = [0.0]
    z = 0.0
    while z < length:
        i = np.searchsorted(zs, z, side="right")
        lo = rates[max(i - 1, 0)]
        hi = rates[min(i, rates.size - 1)]
        r = max(lo, hi, rates[min(i + 1, rates.size - 1)])
        h = _GROWTH / (fine * r)
        if z + 1.5 * h >= length:
            h = length - z
        z = z + h
        out.append(min(z, length))
        if len(out) > _MAX_SEGMENTS:
            raise SlabConvergenceError(
                f"more than {_MAX_SEGMENTS} shooting segments needed "
                f"(rate {r:.3g} over length {length:.3g})")
    return np.array(out)


def _remesh(prob, k, nsteps):
    """Re-place the nodes of piece ``k`` from the rates at its nodes."""
    p = prob.pieces[k]
    rates = _rate(prob.sys, p.s)
    # the rate varies inside a segment too: also at its midpoints
    mid = 0.5 * (p.z[:-1] + p.z[1:])
    ym = prob.evaluate(k, mid, nsteps)
    rm = _rate(prob.sys, ym)
    zs = np.concatenate([p.z, mid])
    order = np.argsort(zs)
    zs, rr = zs[order], np.concatenate([rates, rm])[order]
    new = _mesh(p.z[-1], zs, rr)
    # keep the old nodes unless a segment is too long or most are too short
    need = _GROWTH / np.maximum(np.maximum(rates[:-1], rates[1:]), rm)
    if np.all(np.diff(p.z) <= 1.5 * need) and new.size >= 0.6 * p.z.size:
        return False
    p.s = prob.evaluate(k, new, nsteps)
    p.z = new
    return True


# ---------------------------------------------------------------------------
# The boundary value problem
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Spec:
    """Boundary conditions: entering data at the top; data or a mirror at
    the bottom (``mirror = (a, b)``: ``y_a = y_b`` at the mid-plane)."""

    top_idx: np.ndarray
    top_val: np.ndarray
    bot_idx: Optional[np.ndarray]
    bot_val: Optional[np.ndarray]
    mirror: Optional[tuple]


def _homotopy_values(v, lam):
    return np.where(v > 1.0, v ** lam, 1.0 + lam * (v - 1.0))


def _ends(spec, lam):
    start = ("data", spec.top_idx, _homotopy_values(spec.top_val, lam))
    if spec.mirror is not None:
        end = ("mirror", spec.mirror[0], spec.mirror[1])
    else:
        end = ("data", spec.bot_idx, _homotopy_values(spec.bot_val, lam))
    return start, end


def _full_problem(sys, spec, z, s, lam):
    start, end = _ends(spec, lam)
    return _Problem(sys, [_Piece(z, s, start, end)], split=False)


def _set_lambda(prob, spec, lam):
    start, end = _ends(spec, lam)
    prob.pieces[0].start = start
    prob.pieces[-1].end = end


def _converge(prob, nsteps, **newton):
    """Newton, re-mesh, Newton until the mesh settles."""
    _newton(prob, nsteps, **newton)
    for _ in range(6):
        changed = False
        for k in range(len(prob.pieces)):
            changed |= _remesh(prob, k, nsteps)
        if not changed:
            return
        _newton(prob, nsteps, **newton)


def _homotopy(prob, spec, nsteps):
    """From ``lam = 0`` (isotropic, exact) to ``lam = 1``."""
    lam, step = 0.0, 1.0
    _set_lambda(prob, spec, 0.0)
    _converge(prob, nsteps)
    good = [(p.z.copy(), p.s.copy()) for p in prob.pieces]
    while lam < 1.0:
        nxt = min(1.0, lam + step)
        _set_lambda(prob, spec, nxt)
        try:
            _converge(prob, nsteps, maxiter=12, min_step=1.0 / 64)
        except SlabConvergenceError:
            for p, (z, s) in zip(prob.pieces, good):
                p.z, p.s = z.copy(), s.copy()
            step *= 0.25
            if step < 1e-4:
                raise SlabConvergenceError(
                    f"continuation in the entering densities stalled at "
                    f"{lam:.4g} of the way from P = 1") from None
            continue
        lam = nxt
        good = [(p.z.copy(), p.s.copy()) for p in prob.pieces]
        step = min(2.0 * step, 1.0)


def _fit_fixed(sys, y):
    """``(u, v)`` of the fixed point nearest ``y`` in ``log`` (least squares)."""
    if np.any(y <= 0.0):
        return None
    basis = np.stack([sys.vz, sys.vx], axis=1)
    uv, *_ = np.linalg.lstsq(basis, np.log(y), rcond=None)
    return uv


def fixed_spectrum(sys, uv):
    """Projector rows and decay rates at the fixed point ``uv``.

    Returns ``(C_top, C_bot, rate_top, rate_bot)`` or ``None`` if the
    fixed point is not hyperbolic (other than the two zero eigenvalues).
    """
    F, _ = sys.fixed(uv)
    _, J = sys.rhs_jac(F)
    w, VL = sla.eig(J, left=True, right=False)
    scale = np.max(np.abs(w)) + 1e-300
    zero = np.abs(w) <= 1e-9 * scale
    if zero.sum() != 2:
        return None
    re = w.real
    if np.any(~zero & (np.abs(re) <= 1e-7 * scale)):
        return None

    def rows(mask):
        out = []
        for i in np.flatnonzero(mask):
            if w[i].imag > 0:
                out += [VL[:, i].real, VL[:, i].imag]
            elif w[i].imag == 0:
                out.append(VL[:, i].real)
        return out

    grow, decay = (~zero) & (re > 0), (~zero) & (re < 0)
    C_top = np.array([*sys.W, *rows(grow)])
    C_bot = np.array([*sys.W, *rows(decay)])
    rt = float(np.min(-re[decay])) if decay.any() else math.inf
    rb = float(np.min(re[grow])) if grow.any() else math.inf
    return C_top, C_bot, rt, rb


@dataclass
class Solution:
    """A converged multiple-shooting solution (see :func:`solve_shooting`)."""

    sys: Reduced
    length: float
    prob: _Problem
    nsteps: int
    offset: float           # bottom piece starts at length - offset
    fixed_uv: Optional[np.ndarray]
    widths: tuple
    error: float
    thin: Optional[tuple] = None

    def states(self, z, nsteps=None):
        """``y`` at depths ``z`` in ``[0, length]`` (shape ``(nz, N)``)."""
        n = self.nsteps if nsteps is None else nsteps
        z = np.asarray(z, dtype=float)
        if self.thin is not None:
            y0, f0, lo, hi = self.thin
            y = np.empty(z.shape + (self.sys.N,))
            # top-entering from z = 0, the others from z = length
            y[:] = y0
            y[:, lo] += np.multiply.outer(z, f0[lo])
            y[:, hi] -= np.multiply.outer(self.length - z, f0[hi])
            return y
        if not self.prob.split:
            return self.prob.evaluate(0, z, n)
        top, bot = self.prob.pieces
        L1 = top.z[-1]
        start = self.length - self.offset
        y = np.empty(z.shape + (self.sys.N,))
        F, _ = self.sys.fixed(self.prob.uv)
        y[:] = F
        a = z <= L1
        b = z >= start
        if a.any():
            y[a] = self.prob.evaluate(0, z[a], n)
        if b.any():
            y[b] = self.prob.evaluate(1, z[b] - start, n)
        return y

    def nodes(self):
        """Depths of the shooting nodes (a grid clustered in the layers)."""
        if self.thin is not None:
            return np.array([0.0, self.length])
        p = self.prob.pieces
        if not self.prob.split:
            return p[0].z
        return np.concatenate([p[0].z, self.length - self.offset + p[1].z])


def _thin(sys, spec, length):
    """Two-term expansion of a thin slab, or ``None`` if not thin enough."""
    if spec.mirror is not None:
        return None
    y0 = np.empty(sys.N)
    y0[spec.top_idx] = spec.top_val
    y0[spec.bot_idx] = spec.bot_val
    f0, J = sys.rhs_jac(y0)
    r = float(np.max(np.abs(J).sum(axis=-1)))
    if not (r * length < _THIN):
        return None
    err = (r * length) ** 2 * 4.0 + 8 * EPS
    return (y0, f0, spec.top_idx, spec.bot_idx), err, r


def solve_shooting(sys, spec, length, tol):
    """Solve the slab problem on ``[0, length]``; see the module docstring.

    Raises
    ------
    SlabConvergenceError
        With a message saying how far the solve got.
    """
    thin = _thin(sys, spec, length)
    if thin is not None:
        data, err, r = thin
        return Solution(sys, length, None, 0, 0.0, None, (0.0, 0.0), err,
                        thin=data)
    nsteps = 2
    N = sys.N
    probe = min(length, _PROBE_DEPTH) if sys.fusion else length
    z = _mesh(probe, np.array([0.0]), _rate(sys, np.ones((1, N))))
    prob = _full_problem(sys, spec, z, np.ones((z.size, N)), 0.0)
    _homotopy(prob, spec, nsteps)
    cur = probe
    split = None
    while True:
        if cur >= length:
            break
        split = _try_split(sys, spec, prob, cur, length, nsteps)
        if split is not None:
            prob = split
            break
        nxt = min(length, 4.0 * cur)
        prob = _stretch(sys, spec, prob, cur, nxt, nsteps)
        _converge(prob, nsteps)
        cur = nxt
    if not np.any(spec.top_val) and (spec.mirror is not None
                                     or not np.any(spec.bot_val)):
        if max(float(np.max(np.abs(p.s))) for p in prob.pieces) < 1e-6:
            for p in prob.pieces:               # no chains enter: P = 0
                p.s = np.zeros_like(p.s)
            return Solution(sys, length, prob, nsteps, 0.0, None, (0.0, 0.0),
                            0.0)
    # Step doubling: the estimate of the n-step solve, the 2n-step returned.
    widths = (0.0, 0.0)
    uv = prob.uv if prob.split else None
    while True:
        coarse = [(p.z.copy(), p.s.copy()) for p in prob.pieces]
        coarse_uv = None if uv is None else prob.uv.copy()
        _newton(prob, 2 * nsteps)
        sol = Solution(sys, length, prob, 2 * nsteps,
                       prob.pieces[-1].z[-1] if prob.split else 0.0,
                       prob.uv.copy() if prob.split else None, widths, 0.0)
        zq = _check_points(sol)
        fine = sol.states(zq)
        saved = [(p.z, p.s) for p in prob.pieces]
        saved_uv = None if uv is None else prob.uv
        for p, (zz, ss) in zip(prob.pieces, coarse):
            p.z, p.s = zz, ss
        if coarse_uv is not None:
            prob.uv = coarse_uv
        rough = sol.states(zq, nsteps)
        for p, (zz, ss) in zip(prob.pieces, saved):
            p.z, p.s = zz, ss
        if saved_uv is not None:
            prob.uv = saved_uv
        scale = np.maximum(np.abs(fine), _floor(sys) * np.max(np.abs(fine)))
        trunc = float(np.max(np.abs(fine - rough) / scale))
        if trunc <= 0.5 * tol or nsteps >= 64:
            break
        nsteps *= 2
    rounding = _rounding(prob, 2 * nsteps)
    # A float depth z (and the layer coordinate formed from it) is known to
    # eps z: the profile's own sensitivity to it, eps d |y'| / |y|.
    dlog = np.abs(sys.rhs(fine)) / scale
    dlog[np.ix_(zq == 0.0, spec.top_idx)] = 0.0    # exact entering data
    if spec.mirror is None:
        dlog[np.ix_(zq == length, spec.bot_idx)] = 0.0
    cond = 4.0 * EPS * length * float(np.max(dlog))
    err = trunc + rounding + cond + 100 * EPS
    if trunc + rounding > tol:
        raise SlabConvergenceError(
            f"error estimate {err:.3g} above tol = {tol:g} (truncation "
            f"{trunc:.3g} with {2 * nsteps} steps per segment, rounding "
            f"amplified by the problem's conditioning {rounding:.3g})")
    if prob.split:
        sp = fixed_spectrum(sys, prob.uv)
        widths = (1.0 / sp[2], 1.0 / sp[3])
    sol.error, sol.widths = err, widths
    return sol


def _rounding(prob, nsteps):
    """Error that rounding in the residual (``32 eps |x|`` per condition,
    random signs) causes through the Newton system: the conditioning of
    the discrete problem, first order."""
    x = prob.pack()
    _, A = prob.residual_jacobian(nsteps)
    rng = np.random.default_rng(0)
    big = np.max(np.abs(x))
    dr = 8.0 * EPS * (np.abs(x) + 1e-12 * big) * rng.choice((-1.0, 1.0),
                                                              x.size)
    with np.errstate(all="ignore"):
        dx = spla.spsolve(A, dr)
    rel = np.abs(dx) / np.maximum(np.abs(x), _floor(prob.sys) * big)
    rel[prob.data_entries()] = 0.0      # returned exactly
    if prob.split:
        rel = rel[:-2]                  # the states, not (u, v)
    out = 2.0 * float(np.max(rel))
    return out if math.isfinite(out) else math.inf


def _floor(sys):
    """Densities below this fraction of the largest count absolutely: with
    fusion they are positive; without, they change sign."""
    return 1e-12 if sys.fusion else 1e-4


def _check_points(sol):
    """Nodes and segment midpoints (where the dense output is least exact)."""
    z = sol.nodes()
    mid = 0.5 * (z[:-1] + z[1:])
    return np.union1d(z, mid)


def _stretch(sys, spec, prob, cur, nxt, nsteps):
    """Initial guess at depth ``nxt`` from the solution at depth ``cur``:
    upper half kept, lower half moved down, the mid-state in between."""
    p = prob.pieces[0]
    half = 0.5 * cur
    up = p.z <= half
    zs = np.concatenate([p.z[up], p.z[~up] + (nxt - cur)])
    ss = np.concatenate([p.s[up], p.s[~up]])
    rates = _rate(sys, ss)
    z = _mesh(nxt, zs, rates)
    ymid = prob.evaluate(0, np.array([half]), nsteps)[0]
    s = np.empty((z.size, sys.N))
    lo = z <= half
    hi = z >= nxt - half
    s[lo] = prob.evaluate(0, z[lo], nsteps)
    s[hi] = prob.evaluate(0, z[hi] - (nxt - cur), nsteps)
    s[~lo & ~hi] = ymid
    new = _full_problem(sys, spec, z, s, 1.0)
    return new


def _try_split(sys, spec, prob, cur, length, nsteps):
    """The two-layer problem about the interior fixed point, or ``None``."""
    half = 0.5 * cur
    ymid = prob.evaluate(0, np.array([half]), nsteps)[0]
    uv = _fit_fixed(sys, ymid)
    if uv is None:
        return None
    F, _ = sys.fixed(uv)
    dev = float(np.max(np.abs(ymid - F) / F))
    if dev > 1e-3:
        return None
    sp = fixed_spectrum(sys, uv)
    if sp is None:
        return None
    C_top, C_bot, rt, rb = sp
    ln_dev = max(math.log(max(dev, 1e-300)) + _TAIL, 0.0)
    L1 = half + (ln_dev / rt if math.isfinite(rt) else 0.0) + 1.0
    L2 = half + (ln_dev / rb if math.isfinite(rb) else 0.0) + 1.0
    if L1 + L2 >= length:
        return None
    p = prob.pieces[0]
    # top layer: the solution on [0, half], then F up to L1
    up = p.z <= half
    zt = np.concatenate([p.z[up], [L1]])
    st = np.concatenate([p.s[up], F[None]])
    zt = _mesh(L1, zt, _rate(sys, st))
    s_top = np.empty((zt.size, sys.N))
    a = zt <= half
    s_top[a] = prob.evaluate(0, zt[a], nsteps)
    s_top[~a] = F
    # bottom layer in local coordinates: F, then the solution on [half, cur]
    lo = p.z >= half
    zb = np.concatenate([[0.0], L2 - (cur - p.z[lo])])
    sb = np.concatenate([F[None], p.s[lo]])
    zb = _mesh(L2, zb, _rate(sys, sb))
    s_bot = np.empty((zb.size, sys.N))
    b = zb >= L2 - half
    s_bot[b] = prob.evaluate(0, cur - (L2 - zb[b]), nsteps)
    s_bot[~b] = F
    start, end = _ends(spec, 1.0)
    pieces = [_Piece(zt, s_top, start, ("fixed", C_top)),
              _Piece(zb, s_bot, ("fixed", C_bot), end)]
    new = _Problem(sys, pieces, split=True, uv=uv)
    try:
        for _ in range(3):
            _converge(new, nsteps)
            sp = fixed_spectrum(sys, new.uv)
            if sp is None:
                return None
            new.pieces[0].end = ("fixed", sp[0])
            new.pieces[1].start = ("fixed", sp[1])
            if np.allclose(new.uv, uv, rtol=0, atol=1e-14):
                break
            uv = new.uv.copy()
        _newton(new, nsteps)
    except SlabConvergenceError:
        return None             # the caller continues in depth instead
    return new
