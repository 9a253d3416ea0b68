"""Cartesian trapezoid engine of the 3D icosahedral response (engine).

The field is ``p(r, z) = (2 pi)^-2 int d^2q exp(i q . r) Q(q, z)`` with
``Q = V diag(exp(kappa z)) c``, ``V_top c = g(q)`` (:mod:`._icosa_modes`).
It is approximated by the trapezoid rule on the square grid ``q = h (i, j)``
inside the disc ``|q| <= q_max(z)``.

* Poisson summation: the error of the infinite grid sum is exactly the sum
  of the periodic images ``p(r + 2 pi (k, l) / h)``, so ``h`` is taken from
  the extent of the response (a disc of radius ``R(z)``: the slow fronts at
  slopes up to ``max |Im c|``, Eq. kab, their diffusive width, the load
  width and a short-range margin) and the ``x-y`` window, with the window
  alias-free at step ``2 h``.  Steps form the ladder ``h = 2^-k`` so that
  grids nest and eigen-solves are shared.
* A posteriori: the step-``2 h`` sum (every other node in both directions)
  needs no new solves; ``p_2h - p_h`` is the same sum with the
  coefficients times ``(-1)^i + (-1)^j + (-1)^(i+j)`` (the images at half
  the distance) and its modulus is the aliasing estimate; if it exceeds the
  tolerance the step is halved.
* Cut-off: the envelope ``E = max_s sum_m |w_s V_m c_m| exp(Re kappa_m z)``
  (stress weights ``w_s``) sampled on 8 rays at quarter-octave radii (and ``q = 0``) up to
  where the load's transform is ``1e-312`` of its peak; the tail
  ``(1/2 pi) int_Q^inf q max_rays E dq``, doubled, is the truncation bound,
  scaled up by the ratio of the grid's own envelope sum to the ray model
  on the last quarter-octave annulus when the grid exceeds it.
* Symmetry: real fields (``Q(-q) = conj Q(q)``) halve the grid; a fixed
  point symmetric under the mirror ``y -> -y`` gives the eigen-data at
  ``(qx, -qy)`` by permuting those at ``(qx, qy)`` (only the 10 x 10 fit is
  redone), so eigen-solves are needed on a quarter disc only.
* Evaluation on the ``x-y`` grid: the separable sum ``Re sum_ij A_ij
  exp(i h (i x + j y))`` as two matrix products; the scale ``max |sigma_zz|``
  is also probed on one whole period by a 2D FFT.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sp_fft

from . import _icosa_modes as modes
from .icosa import icosa_star

from ._floats import EPS as _EPS  # noqa: E402
_MAX_HALVINGS = 6
_MAX_NODES = 400_000        # eigen-solves of one grid (memory / time guard)
_CHUNK = 6_000_000          # complex entries of one evaluation block
_N_RAYS = 8
_STRESS = ((2, 2), (0, 0), (1, 1), (0, 1), (0, 2), (1, 2))   # zz xx yy xy xz yz


def stress_weights():
    """Rows ``n_a n_b`` (6, 20) of the six stresses, ``sigma_zz`` first."""
    v = icosa_star().vectors
    return np.array([v[:, a] * v[:, b] for a, b in _STRESS])


def zero_fit(fp, amplitudes, width):
    """Exact ``q = 0`` data of a load: ``kappa0`` (10,), ``B0 = V0 c0``
    (20, 10) and the slow charges ``phi0 = c0[:6]`` (real)."""
    kappa0, V0 = modes.zero_mode(fp, modes.operators(fp))
    c0 = np.linalg.solve(V0[:modes._M], math.pi * width * width
                         * np.asarray(amplitudes, dtype=float))
    return kappa0, V0 * c0, c0[:6].real


class _Level:
    """Eigen-data of the grid ``q = 2^-k (i, j)`` on the half plane
    (``i > 0``, or ``i = 0 < j``), extended in radius on demand."""

    __slots__ = ("h", "radius", "I", "J", "kappa", "C")

    def __init__(self, h, nr, nm):
        self.h = h
        self.radius = 0.0
        self.I = np.empty(0, np.int64)
        self.J = np.empty(0, np.int64)
        self.kappa = np.empty((0, nm), complex)
        self.C = np.empty((0, nr, nm), complex)


class GridSolver:
    """Spectral data of one fixed point and load; evaluates depths.

    Parameters
    ----------
    fp : IcosaFixedPoint
    amplitudes : ndarray, shape (10,)
        Load amplitudes on the top-entering directions 0..9.
    width : float
    rtol : float
    rows : {"sigma_zz", "stress", "all"}
    """

    def __init__(self, fp, amplitudes, width, rtol, rows):
        self.fp = fp
        self.a = np.asarray(amplitudes, dtype=float)
        self.width = float(width)
        self.rtol = float(rtol)
        self.ops = modes.operators(fp)
        ws = stress_weights()
        if rows == "sigma_zz":
            self.W = ws[:1]
        elif rows == "stress":
            self.W = ws
        else:
            self.W = np.concatenate([ws, np.eye(20)])
        self.n_env = 1 if rows == "sigma_zz" else 6     # rows of the estimate
        # Slow fronts: slopes and diffusion constants over the azimuths
        # (offset from a = pi/2, where two branches of symmetric fixed
        # points cross and the eigenvectors of B1 are not defined).
        az = (np.arange(36) + 0.5) * (np.pi / 36)
        self.X, YX, B1, B2 = modes.slow_operators(fp, az)
        c, A = np.linalg.eig(B1)
        d = np.einsum("akl,alm,amk->ak", np.linalg.inv(A), B2, A)
        if np.any(d.real >= 0):
            raise ValueError(
                "the fixed point has no decaying response: a slow branch "
                "kappa = c q + d q^2 has Re d >= 0 (max Re d = "
                f"{d.real.max():.3g}); the dominant chains must point down "
                "(p > 1 on the symmetric lines)")
        self.c_max = float(np.abs(c.imag).max())
        self.D_max = float((-d.real).max())
        kappa0, B0, self.phi0 = zero_fit(fp, self.a, self.width)
        sw = ws @ B0.sum(axis=1).real
        self.force = (float(sw[0]), float(sw[4]), float(sw[5]))   # z, x, y
        self._setup(fp, kappa0, B0)
        # Rays for the cut-off.
        # q = 0 (exact data), then quarter octaves from 1/4 of the load's
        # width scale up to where its transform is 1e-312 of its peak.
        self.q_top = 2 * math.sqrt(720.0) / self.width
        e0 = math.floor(4 * math.log2(0.25 / self.width))
        e = np.arange(e0, math.ceil(4 * math.log2(self.q_top)) + 1)
        rq = 2.0 ** (e / 4.0)
        self.ray_q = np.concatenate([[0.0], rq])
        ra = np.arange(_N_RAYS) * (np.pi / _N_RAYS)
        qq, aa = np.meshgrid(rq, ra, indexing="ij")
        k, C = self._coeffs(*self._modes((qq * np.cos(aa)).ravel(),
                                         (qq * np.sin(aa)).ravel()))
        kre = np.concatenate([np.broadcast_to(self.kappa0.real, (1, _N_RAYS, self.C0.shape[1])),
                              k.real.reshape(qq.shape + (-1,))])
        absC = np.concatenate([np.broadcast_to(np.abs(self.C0[:self.n_env]),
                                               (1, _N_RAYS) + self.C0[:self.n_env].shape),
                               np.abs(C[:, :self.n_env]).reshape(
                                   qq.shape + (self.n_env, -1))])
        self.ray_kappa_re, self.ray_absC = kre, absC
        self.levels = {}
        self.n_solves = qq.size

    def _setup(self, fp, kappa0, B0):
        """The ten decaying modes: top fit, mirror symmetry, ``q = 0``."""
        self.perm = modes.symmetry_permutations(fp).get("my")
        self.top = np.arange(modes._M)
        self.kappa0, self.C0 = kappa0, self.W @ B0

    # -- spectral data ------------------------------------------------------

    def _g(self, q):
        """Radial factor ``pi w^2 exp(-q^2 w^2 / 4)`` of the load's transform."""
        w = self.width
        return math.pi * w * w * np.exp(-(q * w) ** 2 / 4)

    def _modes(self, qx, qy):
        kappa, V = modes.decaying_modes(self.ops, qx, qy)
        return qx, qy, kappa, V

    def _coeffs(self, qx, qy, kappa, V):
        g = self._g(np.hypot(qx, qy))[:, None] * self.a
        c = np.linalg.solve(V[:, self.top, :], g[:, :, None])[:, :, 0]
        return kappa, np.einsum("rn,qnm,qm->qrm", self.W, V, c)

    def _level(self, k, radius):
        """Level ``k`` extended to all half-plane nodes with ``|q| <= radius``."""
        lev = self.levels.get(k)
        if lev is None:
            lev = self.levels[k] = _Level(2.0 ** -k, self.W.shape[0],
                                          self.C0.shape[1])
        if radius <= lev.radius:
            return lev
        h = lev.h
        estimate = 0.5 * math.pi * ((radius / h) ** 2 - (lev.radius / h) ** 2)
        if estimate > 2 * _MAX_NODES:       # refuse before building the grid
            raise ValueError(
                f"the wavevector grid would need about {estimate:.3g} "
                f"eigen-solves (limit {_MAX_NODES:.0e}); use a larger rtol, a "
                "narrower x-y window or smaller depths")
        n = int(math.floor(radius / h))
        i, j = np.meshgrid(np.arange(n + 1), np.arange(-n, n + 1), indexing="ij")
        i, j = i.ravel(), j.ravel()
        r2 = (i * i + j * j) * h * h
        new = ((i > 0) | (j > 0)) & (r2 <= radius * radius) & (
            r2 > lev.radius * lev.radius)
        i, j = i[new], j[new]
        if i.size > _MAX_NODES:
            raise ValueError(
                f"the wavevector grid would need {i.size:.3g} eigen-solves "
                f"(limit {_MAX_NODES:.0e}); use a larger rtol, a narrower "
                "x-y window or smaller depths")
        kappa = np.empty((i.size, self.C0.shape[1]), complex)
        C = np.empty((i.size, self.W.shape[0], self.C0.shape[1]), complex)
        done = np.zeros(i.size, bool)
        # Nested ladder: even nodes from the coarser level.
        prev = self.levels.get(k - 1)
        if prev is not None and prev.I.size:
            ev = (i % 2 == 0) & (j % 2 == 0)
            key_prev = prev.I * (1 << 32) + (prev.J + (1 << 31))
            key = (i // 2) * (1 << 32) + (j // 2 + (1 << 31))
            order = np.argsort(key_prev)
            pos = np.searchsorted(key_prev, key, sorter=order)
            pos = np.minimum(pos, key_prev.size - 1)
            hit = ev & (key_prev[order[pos]] == key)
            kappa[hit], C[hit] = prev.kappa[order[pos[hit]]], prev.C[order[pos[hit]]]
            done |= hit
        todo = np.flatnonzero(~done)
        if self.perm is not None:
            # Mirror y -> -y: solve j >= 0 only; (i, -j) by permutation.
            up = todo[j[todo] >= 0]
            qx, qy, kap, V = self._modes(i[up] * h, j[up] * h)
            kappa[up], C[up] = self._coeffs(qx, qy, kap, V)
            self.n_solves += up.size
            lo = todo[j[todo] < 0]
            if lo.size:
                # A node not taken from the coarser level has its mirror
                # image (i, -j) not taken either (both levels' node sets are
                # mirror symmetric), so the image was solved just now:
                # permute its eigenvectors, redo only the 10 x 10 fit.
                key_up = i[up] * (1 << 32) + (j[up] + (1 << 31))
                order = np.argsort(key_up)
                key = i[lo] * (1 << 32) + (-j[lo] + (1 << 31))
                pos = order[np.minimum(np.searchsorted(key_up, key, sorter=order),
                                       key_up.size - 1)]
                if np.any(key_up[pos] != key):  # pragma: no cover - geometry
                    raise RuntimeError("mirror image missing from the grid")
                kappa[lo] = kap[pos]
                _, C[lo] = self._coeffs(i[lo] * h, j[lo] * h, kap[pos],
                                        V[pos][:, self.perm, :])
        else:
            qx, qy, kap, V = self._modes(i[todo] * h, j[todo] * h)
            kappa[todo], C[todo] = self._coeffs(qx, qy, kap, V)
            self.n_solves += todo.size
        lev.I = np.concatenate([lev.I, i])
        lev.J = np.concatenate([lev.J, j])
        lev.kappa = np.concatenate([lev.kappa, kappa])
        lev.C = np.concatenate([lev.C, C])
        lev.radius = radius
        return lev

    # -- cut-off ------------------------------------------------------------

    def ray_envelope(self, z):
        """``max_rays max_s sum_m |C| e^{Re kappa z}``, shape (nz, n_radii)."""
        e = np.exp(self.ray_kappa_re[None] * z[:, None, None, None])
        env = np.einsum("qasm,zqam->zqas", self.ray_absC, e)
        return env.max(axis=(2, 3))

    def ray_tails(self, z):
        """Doubled tail bound ``2 (1/2pi) int_{q_i}^inf q E dq`` at every ray
        radius ``q_i``, shape (nz, n_radii)."""
        E = self.ray_envelope(z) * self.ray_q
        seg = 0.5 * (E[:, 1:] + E[:, :-1]) * np.diff(self.ray_q) / (2 * np.pi)
        T = np.zeros_like(E)
        T[:, :-1] = 2 * np.cumsum(seg[:, ::-1], axis=1)[:, ::-1]
        return T

    def tail_at(self, T, Q):
        """The tail ``T`` (nz, n_radii) at radii ``Q`` (nz,), log-linear in
        ``q^2`` between the ray radii."""
        q2 = self.ray_q ** 2
        lT = np.log(np.maximum(T, 1e-300))
        return np.exp([np.interp(Q[i] ** 2, q2, lT[i]) for i in range(Q.size)])

    def cutoff(self, T, thr):
        """First radius where the tail ``T`` drops to ``thr`` (nz,), by the
        same interpolation."""
        q2 = self.ray_q ** 2
        lT = np.log(np.maximum(T, 1e-300))
        lt = np.log(thr)
        Q = np.empty(thr.size)
        for i in range(thr.size):
            ok = lT[i] <= lt[i]
            j = int(np.argmax(ok)) if ok.any() else q2.size - 1
            if j == 0 or not ok.any():
                Q[i] = self.ray_q[j]
                continue
            f = (lT[i, j - 1] - lt[i]) / (lT[i, j - 1] - lT[i, j])
            Q[i] = math.sqrt(q2[j - 1] + f * (q2[j] - q2[j - 1]))
        return Q

    # -- evaluation ---------------------------------------------------------

    def support(self, z):
        """Radius of the disc outside which the response is below rtol."""
        L = math.log(10.0 / self.rtol)
        return (self.c_max * z + np.sqrt(4 * self.D_max * z * L)
                + self.width * math.sqrt(L) + L)

    def evaluate(self, x, y, z):
        """Fields (nrows, nz, ny, nx) and the error budget per depth."""
        nz = z.size
        R = self.support(z)
        width = np.maximum.reduce([x.max() + R, R - x.min(), y.max() + R,
                                   R - y.min()])
        k = np.ceil(np.log2(width / np.pi)).astype(int)
        T_all = self.ray_tails(z)
        # A priori scale: the L1 bound (1/2pi) int q E dq of max |sigma|
        # (half the doubled tail from q = 0); the loop tightens the
        # cut-off where the measured max is smaller.
        tol_abs = 0.3 * self.rtol * 0.5 * T_all[:, 0]
        out = np.empty((self.W.shape[0], nz, y.size, x.size))
        alias = np.zeros(nz)
        trunc = np.zeros(nz)
        noise = np.zeros(nz)
        scale = np.zeros(nz)
        hstep = np.zeros(nz)
        qmax = np.zeros(nz)
        todo = np.arange(nz)
        for _ in range(_MAX_HALVINGS + 2):
            if todo.size == 0:
                break
            for kk in np.unique(k[todo]):
                sel = todo[k[todo] == kk]
                T = T_all[sel]
                Q = self.cutoff(T, 0.25 * tol_abs[sel])
                lev = self._level(int(kk), float(Q.max()))
                res = self._evaluate_level(lev, x, y, z[sel], Q, R[sel])
                out[:, sel], alias[sel], noise[sel], scale[sel], grid_ann = res
                tq = self.tail_at(T, Q)
                ray_ann = 0.5 * (self.tail_at(T, Q * 2.0 ** -0.25) - tq)
                ratio = grid_ann / np.maximum(ray_ann, 1e-300)
                trunc[sel] = tq * np.maximum(1.0, ratio)
                hstep[sel] = lev.h
                qmax[sel] = Q
            err = alias + trunc + noise
            target = self.rtol * scale
            bad = err > target
            short = bad & (trunc > 0.5 * target) & (tol_abs > 0.3 * target)
            tol_abs = np.where(short, 0.3 * target, tol_abs)
            images = bad & (alias > 0.5 * target) & (alias > 4 * noise)
            k = np.where(images, k + 1, k)
            todo = np.flatnonzero(short | images)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(scale > 0, (alias + trunc + noise)
                           / np.where(scale > 0, scale, 1.0), np.inf)
        return out, rel, alias + trunc + noise, hstep, qmax

    def _evaluate_level(self, lev, x, y, z, Q, R):
        """Fields, alias, rounding, scale and the grid's last-annulus
        envelope at depths ``z`` with cut-offs ``Q`` on level ``lev``."""
        h = lev.h
        r = np.hypot(lev.I, lev.J) * h
        use = r <= Q.max()
        I, J, kappa, C, r = lev.I[use], lev.J[use], lev.kappa[use], lev.C[use], r[use]
        n = int(np.abs(np.concatenate([I, J, [0]])).max())
        nrow = self.W.shape[0]
        ne = self.n_env
        nt = nrow + ne
        sign = ((-1.0) ** (I & 1) + (-1.0) ** (J & 1) + (-1.0) ** ((I + J) & 1))
        Ex = np.exp(1j * np.outer(x, np.arange(n + 1) * h))        # (nx, n+1)
        Ey = np.exp(1j * np.outer(np.arange(-n, n + 1) * h, y))    # (2n+1, ny)
        wgt = h * h / (4 * np.pi * np.pi)
        L = 2 * np.pi / h
        N = sp_fft.next_fast_len(max(64, int(96 * L / (2 * R.min())) + 1))
        xp = (np.arange(N) * (L / N) + L / 2) % L - L / 2
        inside = np.hypot(xp[:, None], xp[None, :])
        nzs = z.size
        out = np.empty((nrow, nzs, y.size, x.size))
        alias = np.empty(nzs)
        noise = np.empty(nzs)
        scale = np.empty(nzs)
        grid_ann = np.empty(nzs)
        xabs = max(np.abs(x).max(), np.abs(y).max())
        direct = _EPS * (4 * n * h * xabs + 16 * math.log2(2 * n + 2) + 16)
        per = max(1, _CHUNK // (nt * (n + 1) * (2 * n + 1)))
        for s in range(nzs):
            zz = z[s]
            e = np.exp(kappa * zz)                                   # (nq, 10)
            a = np.einsum("qrm,qm->qr", C, e) * (2 * wgt)            # (nq, nrow)
            a[r > Q[s]] = 0.0
            a0 = (self.C0 @ np.exp(self.kappa0 * zz)) * wgt          # (nrow,)
            env = np.einsum("qsm,qm->qs", np.abs(C[:, :ne]), np.abs(e)).max(axis=1)
            ring = (r > Q[s] * 2.0 ** -0.25) & (r <= Q[s])
            grid_ann[s] = 2 * wgt * env[ring].sum()
            lb = 2 * wgt * env[r <= Q[s]].sum()
            rows = np.concatenate([a, a[:, :ne] * sign[:, None]], axis=1)
            rows0 = np.concatenate([a0, 3.0 * a0[:ne]])
            fld = np.empty((nt, y.size, x.size))
            for r0 in range(0, nt, per):
                r1 = min(nt, r0 + per)
                D = np.zeros((r1 - r0, n + 1, 2 * n + 1), complex)
                D[:, I, J + n] = rows[:, r0:r1].T
                D[:, 0, n] += rows0[r0:r1]          # (Q(0) real: Re a0 = a0)
                T = D @ Ey                                   # (b, n+1, ny)
                fld[r0:r1] = np.einsum("xi,biy->byx", Ex, T).real
            out[:, s] = fld[:nrow]
            alias[s] = np.abs(fld[nrow:]).max()
            l1 = np.abs(rows).sum(axis=0).max() + np.abs(rows0).max()
            noise[s] = direct * l1 + 100 * _EPS * lb
            # Probe: sigma_zz on one whole period (full-plane coefficients
            # folded modulo N, one inverse FFT).
            F = np.zeros((N, N), complex)
            np.add.at(F, (I % N, J % N), 0.5 * a[:, 0])
            np.add.at(F, ((-I) % N, (-J) % N), 0.5 * np.conj(a[:, 0]))
            F[0, 0] += a0[0]
            grid = sp_fft.ifft2(F).real * (N * N)
            probe = np.abs(grid[inside <= R[s]]).max()
            scale[s] = max(np.abs(fld[0]).max(), probe)
        return out, alias, noise, scale, grid_ann


class SlowSolver(GridSolver):
    """The six-mode slow theory on the same grid: ``Q = G(q) X exp(z K(q))
    phi0`` with the second-order generator ``K = q B1(a) + q^2 B2(a)``
    (:func:`._icosa_modes.slow_operators`) and the load's charges
    ``phi0``; the fast modes are dropped (the large-depth form)."""

    def _setup(self, fp, kappa0, B0):
        self.perm = None
        _, _, B1, B2 = modes.slow_operators(fp, [0.0, np.pi / 2, np.pi / 4])
        self.B1x, self.B1y = B1[0], B1[1]
        self.B2xx, self.B2yy = B2[0], B2[1]
        self.B2xy = B2[2] - 0.5 * (B2[0] + B2[1])      # (cross term) / 2
        self.kappa0 = np.zeros(6, complex)
        self.C0 = (self.W @ self.X * self.phi0).astype(complex)

    def _modes(self, qx, qy):
        K = (qx[:, None, None] * self.B1x + qy[:, None, None] * self.B1y
             + (qx * qx)[:, None, None] * self.B2xx
             + (qy * qy)[:, None, None] * self.B2yy
             + (2 * qx * qy)[:, None, None] * self.B2xy)
        lam, A = np.linalg.eig(K)
        return qx, qy, lam, A

    def _coeffs(self, qx, qy, lam, A):
        c = np.linalg.solve(A, np.broadcast_to(self.phi0.astype(complex),
                                               (qx.size, 6))[:, :, None])[:, :, 0]
        c *= (self._g(np.hypot(qx, qy)) / self._g(np.zeros(1)))[:, None]
        return lam, np.einsum("rn,nl,qlm,qm->qrm", self.W, self.X, A, c)
