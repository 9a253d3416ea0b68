"""Alias-controlled trapezoid wavenumber rule for the response (``p`` away from 1).

The half-line integral of Eq. responseform,

    p(x, z) = (1/pi) Re int_0^inf exp(i q x) Q(q, z) dq,

is summed on the nested ladder ``q = j h``, ``h = 2^-k``.  Its error is
exactly the periodic images ``p(x + 2 pi n / h)`` (Poisson summation): the
step is chosen so that one period ``2 pi / h`` holds twice the response's
extent (peaks at ``c_j z`` of variance ``2 D_j z``, Eq. responselargez,
widened by the load, and near ``p = 1`` the slow tail of range ``D / c``)
and the ``x`` asked for, and the images are estimated by ``|p_h - p_2h|``,
which is ``|p_h|`` half a period away (the same sum with the coefficients
times ``(-1)^j``).  The sum is cut where the rigorous envelope of the three
stresses, ``max_s sum_nm |w_sn B_nm| exp(Re kappa_m z)`` (Eq. stresstensor),
has a doubled tail below the target, checked on the grid, a few nodes past
its end and the dyadic ``q = 2^e`` up to where the load's transform is
``1e-312`` of its peak.  Where the estimate exceeds the tolerance the range
is lengthened (truncation) or the step halved (images).

The sums at every ``x`` are exact chirp-z transforms (:mod:`dfcn._czt`).  The
eigen-data on each step are kept and extended in ``q`` on demand; every
wavenumber is an exact dyadic number, so grids and envelope samples share
their eigen-solves.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import fft as sp_fft
from scipy import special

from ._czt import _is_uniform, _period_sum, _sum

from ._floats import EPS as _EPS  # noqa: E402
_MAX_HALVINGS = 8        # a posteriori refinements of the step per depth
MAX_NODES = 1_000_000    # q nodes of one depth (memory guard)
_CHUNK = 4_000_000       # complex entries of Q evaluated at once


class _Grid:
    """Spectral data on ``q_n = n h`` (n = 0..N-1), extended on demand;
    ``absS = sum_n |w_sn B_nm|`` (the three stresses) is kept for the
    envelope; the node ``q = 0`` (``kappa0``, ``B0``, ``absS0``) starts it."""

    __slots__ = ("h", "kappa", "B", "absS")

    def __init__(self, h, kappa0, B0, absS0):
        self.h = h
        self.kappa = kappa0[None]
        self.B = B0[None]
        self.absS = absS0[None]


class _Plan(NamedTuple):
    """Cut-off of the trapezoid sum at each depth of one ladder step."""

    last: np.ndarray        # index of the last node used
    tail: np.ndarray        # envelope tail bound beyond it (absolute)
    lb: np.ndarray          # (h / pi) max_s sum_j sum_nm |w_sn B_nm| e^{Re kappa_m z}


class TrapezoidRule:
    """The trapezoid rule of one solver (module docstring).

    Parameters
    ----------
    modes : callable
        ``modes(q) -> (kappa (nq, m), B (nq, 6, m))``: the decaying modes
        times their coefficients, ``B = V c`` (``V_top c = g_top``), at
        nonzero ``q``.
    moduli : callable
        ``moduli(B) -> sum_n |w_sn B_nm|`` (..., 3, m): the weights of the
        stresses' envelope.
    kappa0, B0 : ndarray, shapes (m,), (6, m)
        The exact ``q = 0`` data.
    w_sig : ndarray (3, 6)
        Stress weights (Eq. stresstensor).
    branches : SlowBranches
        Slopes ``c_j`` and diffusion constants ``D_j`` (Eq. kab).
    width : float
        The load's width.
    force : tuple of float
        ``(F_z, F_x)`` of the scaled amplitudes.
    amplitudes : ndarray
        The (scaled) load amplitudes on ``star.top``.
    tail_range : float
        ``D / c``, the range of the slow tail near ``p = 1``.
    large_q_rate : float
        Large-``q`` decay rate of the slowest decaying mode.
    e_top : int
        Beyond ``2^e_top`` the load's transform is negligible (``1e-312``).
    """

    def __init__(self, modes, moduli, kappa0, B0, w_sig, branches, width,
                 force, amplitudes, tail_range, large_q_rate, e_top):
        self._modes = modes
        self._moduli = moduli
        self._kappa0, self._B0 = kappa0, B0
        self._absS0 = moduli(B0)
        self._m = m = kappa0.shape[0]
        self.w_sig = w_sig
        self.branches = branches
        self.width = width
        self._force_floor = max(abs(force[0]), abs(force[1]),
                                1e-3 * np.abs(amplitudes).sum() * width)
        self.tail_range = tail_range
        self.large_q_rate = large_q_rate
        self.e_top = e_top
        self._env_q = np.empty(0)
        self._env_kappa = np.empty((0, m), complex)
        self._env_B = np.empty((0, 6, m), complex)
        self._env_absS = np.empty((0, 3, m))
        self._env_re = np.empty((0, m))
        self._sparse_done = set()
        self._grids = {}

    def cost(self, x, z, rtol):
        """A priori wavenumber nodes (nz,) and work of :meth:`evaluate`."""
        lo, hi = self.support(z, rtol)
        k = self.ladder(float(x.min()), float(x.max()), lo, hi)
        thr = 0.075 * rtol * self.scale_guess(z, lo, hi)
        qc = self.a_priori_cut(z, thr)
        nodes = qc * 2.0 ** k
        nx = x.size
        work = float(((nodes + nx) * np.log2(nodes + nx + 2) * 10).sum())
        return nodes, work

    # -- spectral data ------------------------------------------------------

    def _fetch(self, q, keep):
        """kappa, B at the dyadic wavenumbers ``q``: reused from the grids
        and the envelope store (exact matches) or computed in ONE eigen
        call; the new points flagged in ``keep`` join the store."""
        m = self._m
        kappa = np.empty((q.size, m), complex)
        B = np.empty((q.size, 6, m), complex)
        found = np.zeros(q.size, bool)
        if self._env_q.size:
            i = np.minimum(np.searchsorted(self._env_q, q), self._env_q.size - 1)
            ok = self._env_q[i] == q
            kappa[ok], B[ok] = self._env_kappa[i[ok]], self._env_B[i[ok]]
            found |= ok
        for kk, g in self._grids.items():
            j = q * 2.0 ** kk                       # exact (power of two)
            ji = np.minimum(j, g.kappa.shape[0]).astype(np.int64)
            ok = ~found & (ji == j) & (ji < g.kappa.shape[0])
            kappa[ok], B[ok] = g.kappa[ji[ok]], g.B[ji[ok]]
            found |= ok
        new = ~found
        if new.any():
            kappa[new], B[new] = self._modes(q[new])
            store = new & keep
            if store.any():
                eq = np.concatenate([self._env_q, q[store]])
                order = np.argsort(eq, kind="stable")
                self._env_q = eq[order]
                self._env_kappa = np.concatenate(
                    [self._env_kappa, kappa[store]])[order]
                self._env_B = np.concatenate([self._env_B, B[store]])[order]
                # (the stress moduli of the new samples only)
                self._env_absS = np.concatenate(
                    [self._env_absS, self._moduli(B[store])])[order]
                self._env_re = self._env_kappa.real.copy()
        return kappa, B

    def _grid(self, k, n=1, extra=None):
        """The grid ``q = j 2^-k`` extended to ``n`` nodes; the envelope
        points ``extra`` are fetched in the same eigen call."""
        g = self._grids.get(k)
        if g is None:
            g = self._grids[k] = _Grid(2.0 ** -k, self._kappa0, self._B0,
                                       self._absS0)
        have = g.kappa.shape[0]
        extra = np.empty(0) if extra is None else extra
        if n > have or extra.size:
            qn = np.arange(have, max(n, have)) * g.h
            keep = np.arange(qn.size + extra.size) >= qn.size
            kappa, B = self._fetch(np.concatenate([qn, extra]), keep)
            if qn.size:
                g.kappa = np.concatenate([g.kappa, kappa[:qn.size]])
                g.B = np.concatenate([g.B, B[:qn.size]])
                g.absS = np.concatenate([g.absS,
                                         self._moduli(B[:qn.size])])
        return g

    # -- quadrature plan ----------------------------------------------------

    def support(self, z, tol):
        """Estimated x-interval [lo, hi] outside which |p| < tol (relative)."""
        c, D = self.branches
        L = math.log(10.0 / tol)
        # Gaussian peaks, the load width and an O(1) short-range margin.
        spread = (np.sqrt(4 * D.max() * z * L) + self.width * math.sqrt(L)
                  + L)
        # Near p = 1 the low-q form (Eq. kab) holds only for |q| < ~c / D
        # and the field has a sign-changing tail: a hump at |x| ~ D / c
        # decaying like exp(-0.75 c |x| / D) (p = 1.003, 1.01).  With a
        # window short of the hump, |p_h - p_2h| (the field half a period
        # away) falls near the tail's zero and misses images up to 30x
        # larger; from a window covering the hump the halvings are honest.
        spread = np.maximum(spread, self.tail_range)
        return c.min() * z - spread, c.max() * z + spread

    def scale_guess(self, z, lo, hi):
        """A priori (under-)estimate of max |sigma_zz| at depth z."""
        return self._force_floor / (hi - lo + self.width)

    def ladder(self, xlo, xhi, lo, hi):
        """Ladder index k of the step ``h = 2^-k`` for each depth."""
        width = np.maximum(hi - xlo, xhi - lo)
        # Twice the alias-free window: the step-2h estimate must be clean too.
        return np.ceil(np.log2(2 * width / (2 * np.pi))).astype(int)

    def _envelope(self, absS, re, z):
        """``sum_nm |w_sn B_nm| e^{Re kappa_m z}``, shape (nz, nq, 3): the
        envelopes of the three stresses (Eq. stresstensor weights)."""
        return np.einsum("qsm,zqm->zqs", absS,
                         np.exp(re[None] * z[:, None, None]))

    def a_priori_cut(self, z, thr):
        """Predicted cut-off (nz,) where the tail ``(2/pi) int_q^inf E`` of
        a model envelope drops to ``thr``: the stresses' envelope at
        ``q = 0`` times the load's Gaussian and ``exp(-z min(D q^2, r))``,
        ``D`` the smaller diffusion constant (Eq. kab) and ``r`` the large-q
        decay rate of the slowest decaying mode (``large_q_rate``).
        Only a first guess for the grid (the plan checks it)."""
        w = self.width
        D = float(self.branches.D.min())
        r = self.large_q_rate
        qc = math.sqrt(r / D)
        A = float(self._absS0.sum(axis=1).max())
        Q = np.geomspace(1e-3 * min(qc, 1.0 / w), 2.0 ** self.e_top, 512)
        beta = np.sqrt(w * w / 4 + D * z)[:, None]                   # (nz, 1)
        slow = (np.sqrt(np.pi) / (2 * beta)) * np.maximum(
            special.erfc(beta * np.minimum(Q, qc)) - special.erfc(beta * qc), 0.0)
        sat = (np.sqrt(np.pi) / w) * np.exp(-r * z)[:, None] * special.erfc(
            np.maximum(Q, qc) * (w / 2))
        T = (2 * A / np.pi) * (slow + sat)
        ok = T <= thr[:, None]
        return np.where(ok.any(axis=1), Q[np.argmax(ok, axis=1)], Q[-1])

    def plan(self, k, z, thr, fail, zz_only=False):
        """Cut-off node of the grid ``h = 2^-k`` at depths ``z``: the first
        node beyond which the envelope tail is ``<= thr`` (absolute).

        The tail ``(2/pi) int_q^inf max_s sum_nm |w_sn B_nm| e^{Re kappa_m z}
        dq`` (the rigorous envelope of the stresses ``sum_n w_sn Q_n``,
        Eq. stresstensor, doubled for safety) is the
        trapezoid rule on the grid nodes, then on envelope samples beyond
        the grid's end: nodes ``end + 2^i`` up to twice the end and the
        dyadic ``q = 2^e`` up to where the load's transform is ``1e-312`` of
        its peak.  Where the grid is too short, the crossing is predicted
        from a Gaussian-in-``q^2`` model of the samples, the grid extended
        to it and checked again.  ``fail(i, nodes)`` raises for the node
        budget.  With ``zz_only`` the envelope is that of ``sigma_zz`` alone
        (all that is then evaluated).
        """
        rows = slice(0, 1) if zz_only else slice(None)
        h = 2.0 ** -k
        if k not in self._sparse_done:
            # First use of this step: the dyadic samples and the grid to the
            # a priori cut-off (plus its end samples) in one eigen call.
            sparse = 2.0 ** np.arange(-k, self.e_top + 1)
            n0 = np.ceil(1.05 * self.a_priori_cut(z, 0.25 * thr).max() / h) + 1
            n0 = int(n0) if n0 <= MAX_NODES else 1    # (over budget: the loop says)
            self._grid(k, n0, np.r_[sparse[sparse > (n0 - 1) * h],
                                    _end_samples(n0, h, self.e_top)])
            self._sparse_done.add(k)
        for it in range(8):
            g = self._grid(k)
            n = g.kappa.shape[0]
            q_end = (n - 1) * h
            i0 = int(np.searchsorted(self._env_q, q_end, side="right"))
            qe = self._env_q[i0:]
            per = max(1, _CHUNK // (3 * (n + qe.size) * self._m))
            T = np.empty((z.size, n + qe.size))
            E = np.empty((z.size, qe.size + 1))
            qs = np.concatenate([np.arange(n) * h, qe])
            envs = []
            for s in range(0, z.size, per):
                zz = z[s:s + per]
                env = self._envelope(g.absS[:, rows], g.kappa.real, zz)  # (., n, s)
                # (kept whole for one chunk; reduced at once for several)
                envs.append(env if per >= z.size else
                            np.cumsum(env, axis=1).max(axis=2))
                Ee = self._envelope(self._env_absS[i0:, rows],
                                    self._env_re[i0:], zz)
                Es = np.concatenate([env, Ee], axis=1).max(axis=2)
                T[s:s + per] = _tails(Es, qs)
                E[s:s + per] = Es[:, n - 1:]
            done = T[:, n - 1] <= thr
            if done.all():
                break
            # Extend: to the predicted crossing, never beyond the first
            # sample whose bound already meets thr (so each round progresses).
            bad = ~done
            ok_e = T[bad, n:] <= thr[bad, None]
            sure = np.where(ok_e.any(axis=1),
                            qe[np.argmax(ok_e, axis=1)] if qe.size else q_end,
                            qe[-1] if qe.size else q_end + h)
            guess = _predict(np.r_[q_end, qe], E[bad], 0.25 * thr[bad])
            Q = sure if it >= 3 else np.minimum(
                sure, np.maximum(1.03 * guess, 1.05 * q_end + h))
            n_new = int(np.ceil(Q.max() / h)) + 1
            if n_new > MAX_NODES:
                fail(int(np.flatnonzero(bad)[np.argmax(Q)]), n_new)
            self._grid(k, n_new, _end_samples(n_new, h, self.e_top))
        last = np.argmax(T[:, :n] <= thr[:, None], axis=1)
        last = np.where(T[:, n - 1] <= thr, last, n - 1)
        i = np.arange(z.size)
        # Rounding scale of V c in the stresses: (h / pi) max_s sum_{j <= last} env.
        lb = np.concatenate([e if e.ndim == 2 else np.cumsum(e, axis=1).max(axis=2)
                             for e in envs])
        return _Plan(last=last, tail=T[i, last], lb=lb[i, last] * (h / np.pi))

    # -- evaluation ---------------------------------------------------------

    def evaluate(self, x, z, rtol, zz_only):
        """Fields and error terms at points ``x`` (1-D), depths ``z``.

        The ladder step of each depth from the response's support and the
        ``x`` asked for, the cut-off from the envelope tail (:meth:`plan`);
        then, while the estimate exceeds ``rtol`` of the measured scale, a
        longer ``q`` range (truncation) or a halved step (images), at most
        ``_MAX_HALVINGS`` times.  Returns ``P (nf, nz, nx)``, ``err`` and
        ``scale`` (per depth, absolute), the step ``h`` and ``q_max``.
        """
        xlo, xhi = float(x.min()), float(x.max())
        lo, hi = self.support(z, rtol)
        tol_abs = 0.3 * rtol * self.scale_guess(z, lo, hi)
        k = self.ladder(xlo, xhi, lo, hi)
        uniform = _is_uniform(x)
        nz = z.size
        P = np.empty((1 if zz_only else 6, nz, x.size))
        scale = np.zeros(nz)
        hstep = np.empty(nz)
        qmax = np.empty(nz)
        todo = np.arange(nz)
        alias = np.zeros(nz)
        trunc = np.zeros(nz)
        noise = np.zeros(nz)

        def fail(i, nodes, sel=None):
            a, b = lo[sel][i], hi[sel][i]
            tail = self.tail_range
            if a <= xlo and xhi <= b:
                # The x asked for lie inside the response's own extent:
                # the grid is set by that extent (near p = 1 its slow tail
                # of range D / c) and by rtol, not by x.
                raise ValueError(
                    f"the response at depth z = {z[sel][i]:g} extends over "
                    f"about [{a:.4g}, {b:.4g}] (slow-tail range D/c = "
                    f"{tail:.3g}): at rtol = {rtol:g} an alias-free "
                    "grid would need "
                    f"{nodes:.3g} wavenumbers (limit {MAX_NODES:.0e}); use a "
                    "larger rtol (or p farther from 1)")
            raise ValueError(
                f"x range [{xlo:g}, {xhi:g}] is too wide for depth z = "
                f"{z[sel][i]:g}: an alias-free grid would need {nodes:.3g} "
                f"wavenumbers (limit {MAX_NODES:.0e}); ask for a narrower x "
                "range (the response there is supported in about "
                f"[{a:.4g}, {b:.4g}])")

        for _ in range(_MAX_HALVINGS + 2):
            if todo.size == 0:
                break
            for kk in np.unique(k[todo]):
                sel = todo[k[todo] == kk]
                kk = int(kk)
                plan = self.plan(kk, z[sel], 0.25 * tol_abs[sel],
                                  lambda i, nodes, sel=sel: fail(i, nodes, sel),
                                  zz_only)
                out = self._evaluate_grid(x, z[sel], kk, plan, uniform,
                                          lo[sel], hi[sel], zz_only)
                P[:, sel], alias[sel], noise[sel], scale[sel] = out
                trunc[sel] = plan.tail
                hstep[sel] = 2.0 ** -kk
                qmax[sel] = plan.last * 2.0 ** -kk
            err = alias + trunc + noise
            target = rtol * scale
            bad = err > target
            # Truncation too large for the measured scale: longer q range.
            short = bad & (trunc > 0.5 * target) & (tol_abs > 0.3 * target)
            tol_abs = np.where(short, 0.3 * target, tol_abs)
            # Images too close: halve the step (unless rounding dominates the
            # difference p_h - p_2h, where a finer step cannot help).
            images = bad & (alias > 0.5 * target) & (alias > 4 * noise)
            k = np.where(images, k + 1, k)
            todo = np.flatnonzero((short | images) & (k <= self._kmax(qmax)))
        return P, alias + trunc + noise, scale, hstep, qmax

    def _kmax(self, qmax):
        """Largest ladder index allowed by the node budget."""
        return np.floor(np.log2(MAX_NODES / np.maximum(qmax, 1e-300)))

    def _evaluate_grid(self, x, z, k, plan, uniform, lo, hi, zz_only=False):
        """Fields; absolute alias and rounding estimates; scales.

        Grid step ``h = 2^-k``, nodes ``0 .. plan.last`` per depth.  The
        step-``2h`` field needs no second sum: every other node of the
        ``h`` grid gives ``p_2h(x) = p_h(x) + p_h(x + pi/h)`` (the period
        halves), so ``|p_h - p_2h|`` is ``|p_h|`` half a period away, the
        same sum with the coefficients times ``(-1)^j``.  The fields, these
        shifted stresses and ``sigma_zz`` on one whole period (the probes of
        the scale) come from one packed transform and one FFT.  With
        ``zz_only`` the fields are ``sigma_zz`` alone (1, nz, len(x)), its
        shifted copy the only alias row: two rows per depth, not nine.
        """
        g = self._grids[k]
        h = g.h
        n = int(plan.last.max()) + 1
        kappa, B = g.kappa[:n], g.B[:n]
        nz, m = z.size, x.size
        # Rounding of the sums (relative to sum |a|): phases q x, FFTs.
        # (the phases q x carry the rounding eps |x| of the points asked for).
        xabs = max(abs(x[0]), abs(x[-1])) if uniform else np.abs(x).max()
        direct = _EPS * (2 * n * h * xabs + 16 * math.log2(2 * n + m) + 16)
        # Probes of the scale: sigma_zz at x_j = j L / N (one period L),
        # about 96 of them across the estimated support at each depth.
        L = 2 * np.pi / h
        N = sp_fft.next_fast_len(max(64, int(96 * L / np.min(hi - lo)) + 1))
        # (each period folded about the middle of that depth's support)
        mid = 0.5 * (lo + hi)[:, None]
        xp = (np.arange(N) * (L / N) - mid + L / 2) % L - L / 2 + mid
        inside = (xp >= lo[:, None]) & (xp <= hi[:, None])       # (nz, N)
        j = np.arange(n)
        # Trapezoid weights and the cut-off of each depth; -(-1)^j.
        wts = np.where(j <= plan.last[:, None], h / np.pi, 0.0)
        wts[:, 0] *= 0.5
        sign = (j & 1) * 2.0 - 1.0
        # Rows of the packed transform: the fields (the six Q_n, or sigma_zz
        # alone), then the stresses times -(-1)^j (sigma_zz first).
        nf, ns = (1, 1) if zz_only else (6, 3)
        Bzz = np.einsum("n,qnm->qm", self.w_sig[0], B) if zz_only else None
        # Depths per chunk: the exponentials e (n x modes), the packed rows
        # a (n each) and their sums f (m each) within _CHUNK entries.
        nr = nf + ns
        per = max(1, _CHUNK // ((kappa.shape[1] + nr) * n + nr * m))
        P = np.empty((nf, nz, m))
        err_alias = np.empty(nz)
        scale = np.empty(nz)
        l1 = np.empty(nz)
        for s in range(0, nz, per):
            c = min(per, nz - s)
            e = np.exp(kappa * z[s:s + per, None, None])
            e *= wts[s:s + per, :, None]
            a = np.empty((c, nr, n), complex)
            if zz_only:
                np.einsum("qm,zqm->zq", Bzz, e, out=a[:, 0])    # weighted sigma_zz
                a[:, 1] = a[:, 0]
            else:
                np.einsum("qnm,zqm->znq", B, e, out=a[:, :6])   # weighted Q
                np.einsum("sn,znq->zsq", self.w_sig, a[:, :6], out=a[:, 6:])
            a[:, nf:] *= sign                                    # p_h - p_2h
            f = _sum(a.reshape(-1, n), h, x, uniform).reshape(c, nr, m)
            P[:, s:s + per] = f[:, :nf].swapaxes(0, 1)
            err_alias[s:s + per] = np.abs(f[:, nf:]).reshape(c, -1).max(axis=1)
            probe = _period_sum(a[:, nf] * sign, N)              # sigma_zz, (c, N)
            probe = np.where(inside[s:s + per], np.abs(probe), 0.0).max(axis=1)
            szz = f[:, 0] if zz_only else self.w_sig[0] @ f[:, :6]
            scale[s:s + per] = np.maximum(np.abs(szz).max(axis=1), probe)
            l1[s:s + per] = np.abs(a[:, :nf]).sum(axis=2).max(axis=1)
        # Rounding: of the transform, and of V c where the eigenvectors
        # are nearly parallel (c large, cancelling).
        err_noise = direct * l1 + 100 * _EPS * plan.lb
        return P, err_alias, err_noise, scale


def _end_samples(n, h, e_top):
    """Envelope samples past the end ``(n - 1) h`` of a grid: the nodes
    ``end + 2^i h`` up to about twice the end (and below ``2^e_top``)."""
    j = n - 1 + 2 ** np.arange(1, max(1, math.ceil(math.log2(n))) + 1)
    return j[j * h < 2.0 ** e_top] * h


def _predict(q, E, thr):
    """First ``q`` where the tail ``(2/pi) int_q^inf E`` of a Gaussian-in-
    ``q^2`` interpolation of samples ``E`` (nz, len(q)) drops to ``thr``.

    A prediction only (the grid is then checked with the trapezoid bound):
    each interval is interpolated log-linearly in ``q^2`` on 32 sub-points.
    """
    t = np.arange(32) / 32.0
    q2 = q * q
    Q2 = np.append((q2[:-1, None] + np.diff(q2)[:, None] * t).ravel(), q2[-1])
    lE = np.log(np.maximum(E, 1e-300))
    lsub = lE[:, :-1, None] + (lE[:, 1:] - lE[:, :-1])[:, :, None] * t
    Es = np.exp(np.concatenate([lsub.reshape(E.shape[0], -1), lE[:, -1:]], axis=1))
    Qs = np.sqrt(Q2)
    ok = _tails(Es, Qs) <= thr[:, None]
    return Qs[np.argmax(ok, axis=1)]


def _tails(E, q):
    """``(2/pi) int_(q_i)^(q_end) E dq`` at every node ``q_i`` (0 at the
    last), by the trapezoid rule on the samples ``E`` (nz, len(q)): the
    envelope tail (doubled) of :meth:`TrapezoidRule.plan`."""
    T = np.zeros_like(E)
    seg = (E[:, 1:] + E[:, :-1]) * np.diff(q)          # 2 x trapezoid
    T[:, :-1] = np.cumsum(seg[:, ::-1], axis=1)[:, ::-1] / np.pi
    return T
