"""Decaying modes of the response with the coefficients of its load.

Each Fourier mode of the linearised Eq. discretemaster obeys Eq. linearh;
the response keeps only the ``m = len(star.top)`` decaying eigenmodes, their
amplitudes fixed by the load's entering components::

    Q(q, z) = V(q) diag(exp(kappa_j(q) z)) c(q),   V_top(q) c(q) = g_top(q).

Here are ``kappa_j(q)`` and ``B(q) = V(q) c(q)`` (columns ``V_j c_j``): by
:func:`dfcn.spectrum.decaying_modes` (the accurate path), by plain batched
eig of ``M(q)`` near ``q = 0`` for the graded rule (with the decaying
subspace's conditioning), and exactly at ``q = 0`` (the null space
``span{P vz, P vx}`` plus the fast decaying modes), which fixes the forces
``int sigma_zz dx`` and ``int sigma_xz dx`` (force balance).
"""

from __future__ import annotations

import numpy as np

from .linear import fourier_operator
from .spectrum import decaying_modes

from ._floats import EPS as _EPS  # noqa: E402
_Q_NEAR = 1.0            # modes_plain: plain eig below, decaying_modes above


class LoadedModes:
    """The decaying modes of one fixed point with one load's coefficients.

    Parameters
    ----------
    fixed_point : FixedPoint
    star : Star
    transform : callable
        ``transform(q) -> g (nq, m)``: the load's entering components
        ``g_i(q)`` on ``star.top``.
    polish : bool
        Whether :func:`dfcn.spectrum.decaying_modes` polishes the roots.
    """

    def __init__(self, fixed_point, star, transform, polish):
        self.fixed_point = fixed_point
        self.star = star
        self.top = np.array(star.top)
        self.transform = transform
        self.polish = polish
        self._w_abs = np.abs(star.stress_weights)

    def modes(self, q):
        """kappa (nq, m) and B = V c (nq, 6, m) at nonzero q."""
        try:
            dm = decaying_modes(self.fixed_point, q, polish=self.polish)
        except ValueError as err:
            raise ValueError(f"{err}: the fixed point has no decaying "
                             "response for this star (check p / tilt)") from None
        V = dm.vectors
        g = self.transform(dm.q)[:, :, None]
        return dm.kappa, V * _solve(V[:, self.top, :], g)[:, None, :]

    def modes_plain(self, q):
        """For the graded rule: :meth:`modes` for ``q >= 1``, below plain
        batched eig of ``M(q)`` (Eq. linearh); and ``||M||_F / sep`` (n,),
        ``sep`` the distance of the decaying roots from the others: the
        relative rounding of the decaying subspace in units of eps.

        Absolute error ``~ eps ||M||`` in ``kappa``, enough for
        ``rtol >= 1e-8`` (near ``q = 0`` close to ``p = 1`` the polynomial
        roots of :func:`decaying_modes` are polished one by one, which costs
        more than the whole rule).  Rows where the Bauer-Fike radius of eig
        reaches the sign of a real part are in doubt (only at q within
        ~1e-8 of 0, close to p = 1): they take the accurate path."""
        far = q >= _Q_NEAR
        if far.any():
            # Away from q = 0 the decaying roots are well separated from
            # the rest: the (faster, batched) path of decaying_modes.
            kf, Bf = self.modes(q[far])
            if far.all():
                return kf, Bf, np.full(q.size, 100.0)
            kn, Bn, cn = self.modes_plain(q[~far])
            kappa = np.empty((q.size,) + kf.shape[1:], complex)
            B = np.empty((q.size,) + Bf.shape[1:], complex)
            cond = np.full(q.size, 100.0)
            kappa[far], B[far] = kf, Bf
            kappa[~far], B[~far], cond[~far] = kn, Bn, cn
            return kappa, B, cond
        m = self.top.size
        out_k = np.empty((q.size, m), complex)
        out_B = np.empty((q.size, 6, m), complex)
        gap = np.empty((q.size, 2))
        norm = np.empty(q.size)
        sep = np.empty(q.size)
        for s in range(0, q.size, 4096):
            op = fourier_operator(self.fixed_point, q[s:s + 4096])
            w, v = np.linalg.eig(op.M)
            norm[s:s + 4096] = np.linalg.norm(op.M, axis=(1, 2))
            order = np.argsort(w.real, axis=1)
            ws = np.take_along_axis(w, order, axis=1)
            # (separation of the decaying subspace from the rest)
            sep[s:s + 4096] = np.abs(ws[:, :m, None] - ws[:, None, m:]).min(
                axis=(1, 2))
            gap[s:s + 4096] = np.take_along_axis(w.real, order[:, m - 1:m + 1],
                                                 axis=1)
            order = order[:, :m]
            kappa = np.take_along_axis(w, order, axis=1)
            V = op.lift @ np.take_along_axis(v, order[:, None, :], axis=2)
            g = self.transform(q[s:s + 4096])[:, :, None]
            out_k[s:s + 4096] = kappa
            out_B[s:s + 4096] = V * _solve(V[:, self.top, :], g)[:, None, :]
        # Where the rounding of eig may hide the sign of a real part (its
        # Bauer-Fike radius, 1e3 * 16 eps ||M||_F, reaches a decaying root or
        # the next one), the accurate path.
        r = 1e3 * 16 * _EPS * norm
        doubt = (gap[:, 0] > -r) | (gap[:, 1] < r)
        if doubt.any():
            out_k[doubt], out_B[doubt] = self.modes(q[doubt])
        with np.errstate(divide="ignore"):
            cond = np.where(sep > 0, norm / sep, np.inf)
        return out_k, out_B, np.minimum(cond, 1.0 / _EPS)

    def moduli(self, B):
        """``sum_n |w_sn B_nm|`` (..., 3, m) of ``B`` (..., 6, m): the
        weights of the stresses' envelope (Eq. stresstensor)."""
        return self._w_abs @ np.abs(B)

    def zero_mode(self):
        """Exact q = 0 data: null space of J plus the fast decaying modes.

        With two entering directions (the horizontal star) the two decaying
        modes near ``q = 0`` are the slow pair (``D > 0`` is checked), so
        there is no fast decaying mode and the null space is the whole
        decaying subspace: no eigen-solve.
        """
        fp, star = self.fixed_point, self.star
        m = len(star.top)
        null = np.stack([fp.P * star.vz, fp.P * star.vx], axis=1)
        if m == 2:
            V = null.astype(complex)
            kappa = np.zeros(2, complex)
        else:
            op = fourier_operator(fp, [0.0])
            w, v = np.linalg.eig(op.M[0])
            scale = max(1.0, np.max(np.abs(w)))
            fast = np.flatnonzero(w.real < -1e-7 * scale)
            if fast.size != m - 2:
                raise ValueError(
                    "the fixed point has no decaying response for this star "
                    f"(found {fast.size} fast decaying modes at q = 0, "
                    f"expected {m - 2})")
            V = np.concatenate([null, op.lift[0] @ v[:, fast]], axis=1)
            kappa = np.concatenate([[0.0, 0.0], w[fast]]).astype(complex)
        g0 = self.transform(np.zeros(1))
        return kappa, V * _solve(V[self.top][None], g0[:, :, None])


def _solve(A, b):
    """``x`` of ``A x = b`` for stacked (nq, m, m), (nq, m, 1): shape (nq, m).
    Two by two (the horizontal star) by Cramer's rule, accurate to
    ``cond(A) eps`` like elimination, without the batched LAPACK overhead."""
    if A.shape[-1] == 2:
        a, b_, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        r0, r1 = b[:, 0, 0], b[:, 1, 0]
        det = a * d - b_ * c
        return np.stack([(d * r0 - b_ * r1) / det, (a * r1 - c * r0) / det], axis=1)
    return np.linalg.solve(A, b)[:, :, 0]
