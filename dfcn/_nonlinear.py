"""Engine of :func:`dfcn.nonlinear.nonlinear_response` (see docs/nonlinear.md).

Unknowns: the perturbation ``u = P - P*`` on a periodic box ``x_j = -L/2 +
j L/N`` (Fourier pseudo-spectral in x) and the nodes ``z_k = z(s_k)`` of a
uniform grid in ``s in [0, 1]`` mapped by ``z(s) = a (exp(b s) - 1)``
(fine near ``z = 0``).  Because the right-hand side of Eq. discretemaster is
quadratic, ``R(P* + u) = J* u + Bq(u)`` exactly, with ``Bq`` the fusion
part of :func:`dfcn.boltzmann` evaluated on ``u``.  Per direction:

* ``vz_n != 0``: the trapezoid rule in ``s`` on ``vz_n du_n/dz = F_n(u)``,
  ``F(u) = J* u + Bq(u) - vx d_x u``;
* ``vz_n = 0`` (lateral chains): ``F_n(u) = 0`` at every node (transport
  along x, solved spectrally);
* ``u_n(x, 0) = a_n exp(-(x/w)^2)`` for ``vz_n > 0``, ``u_n(x, Z) = 0`` for
  ``vz_n < 0``.

Newton's method on the whole system; each step by GMRES, preconditioned by
the same discretisation linearised about ``P*`` (``u = 0``), which is
diagonal in the Fourier modes: per mode a staircase system in z, solved for
all modes at once by orthogonal compactification (a batched QR per node).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.sparse.linalg import LinearOperator

from .star import boltzmann, boltzmann_jacobian


def quadratic_part(u):
    """Fusion terms of Eq. discretemaster evaluated on ``u`` (exact:
    ``R(P* + u) = J* u + quadratic_part(u)`` because ``R(P*) = 0``)."""
    return boltzmann(u) - boltzmann(u, fusion=False)


class ZMap:
    """``z(s) = a (exp(b s) - 1)`` on ``s in [0, 1]``, ``z(1) = Z``, with
    ``z'(0) = Z / ratio`` (``b = 0``: uniform)."""

    def __init__(self, Z, ratio):
        self.Z = float(Z)
        ratio = max(float(ratio), 1.0)
        if ratio <= 1.0 + 1e-9:
            self.b = 0.0
            self.a = self.Z
        else:
            # (e^b - 1)/b = ratio
            f = lambda b: math.expm1(b) / b - ratio  # noqa: E731
            hi = 1.0
            while f(hi) < 0:
                hi *= 2.0
            self.b = brentq(f, 1e-12, hi, xtol=1e-14)
            self.a = self.Z / math.expm1(self.b)

    def z(self, s):
        s = np.asarray(s, dtype=float)
        if self.b == 0.0:
            return self.Z * s
        return self.a * np.expm1(self.b * s)

    def dz(self, s):
        s = np.asarray(s, dtype=float)
        if self.b == 0.0:
            return np.full_like(s, self.Z)
        return self.a * self.b * np.exp(self.b * s)

    def s(self, z):
        z = np.asarray(z, dtype=float)
        if self.b == 0.0:
            return z / self.Z
        return np.log1p(z / self.a) / self.b


class Discretisation:
    """The discrete system on one grid (N points in x, K intervals in s)."""

    def __init__(self, star, Pstar, top_amps, width, L, N, zmap, K,
                 xderiv="spectral"):
        self.star = star
        self.Pstar = np.asarray(Pstar, dtype=float)
        self.J0 = boltzmann_jacobian(self.Pstar)
        self.L, self.N, self.K, self.zmap = float(L), int(N), int(K), zmap
        self.x = -0.5 * L + L * np.arange(N) / N
        self.s = np.linspace(0.0, 1.0, K + 1)
        self.ds = 1.0 / K
        self.zn = zmap.z(self.s)
        self.zp = zmap.dz(self.s)
        q = 2 * np.pi * np.fft.rfftfreq(N, d=L / N)
        if N % 2 == 0:
            q[-1] = 0.0           # Nyquist: the real derivative drops it
        self.q = q
        self.top = np.array(star.top)
        self.bot = np.array(star.bottom)
        self.lat = np.array(star.lateral, dtype=int)
        self.dif = np.array([n for n in range(6) if star.vz[n] != 0.0])
        self.vz = np.asarray(star.vz)
        self.vx = np.asarray(star.vx)
        self.g_top = np.asarray(top_amps)[:, None] * np.exp(-(self.x / width) ** 2)
        self.shape = (6, K + 1, N)
        self.size = 6 * (K + 1) * N
        self._pre = None
        self.xderiv = xderiv

    # -- operators -----------------------------------------------------
    def dx(self, u):
        if self.xderiv == "fd4":
            h = self.L / self.N
            r = lambda k: np.roll(u, -k, axis=-1)  # noqa: E731
            return (8 * (r(1) - r(-1)) - (r(2) - r(-2))) / (12 * h)
        return np.fft.irfft(1j * self.q * np.fft.rfft(u, axis=-1), n=self.N,
                            axis=-1)

    def _F(self, u, Ju):
        return Ju - self.vx[:, None, None] * self.dx(u)

    def _rows(self, u, F, load):
        """Residual rows from the node values ``u`` and ``F``."""
        d, lat = self.dif, self.lat
        top = u[self.top, 0] - load
        inter = (self.vz[d, None, None] * (u[d, 1:] - u[d, :-1]) / self.ds
                 - 0.5 * (self.zp[None, 1:, None] * F[d, 1:]
                          + self.zp[None, :-1, None] * F[d, :-1]))
        latr = F[lat]
        bot = u[self.bot, -1]
        return np.concatenate([top.ravel(), inter.ravel(), latr.ravel(),
                               bot.ravel()])

    def residual(self, u, t=1.0):
        Ju = np.einsum("nm,mkj->nkj", self.J0, u) + quadratic_part(u)
        return self._rows(u, self._F(u, Ju), t * self.g_top)

    def jacobian(self, u):
        """The Newton matrix at ``u`` as a :class:`LinearOperator`."""
        Jac = boltzmann_jacobian(self.Pstar[:, None, None] + u)
        shape = self.shape
        zero = np.zeros((len(self.top), self.N))

        def mv(v):
            v = v.reshape(shape)
            Jv = np.einsum("nmkj,mkj->nkj", Jac, v)
            return self._rows(v, self._F(v, Jv), zero)

        return LinearOperator((self.size, self.size), matvec=mv, dtype=float)

    def split(self, r):
        """Residual vector -> (top, inter, lat, bot) arrays."""
        m, nd, nl, nb = len(self.top), len(self.dif), len(self.lat), len(self.bot)
        K, N = self.K, self.N
        sizes = [m * N, nd * K * N, nl * (K + 1) * N, nb * N]
        parts = np.split(r, np.cumsum(sizes)[:-1])
        return (parts[0].reshape(m, N), parts[1].reshape(nd, K, N),
                parts[2].reshape(nl, K + 1, N), parts[3].reshape(nb, N))

    # -- preconditioners ---------------------------------------------
    def fourier_solver(self):
        """The linear theory about P*: per Fourier mode ``A = J* - i q Vx``."""
        if self._pre is None:
            A = (self.J0[None].astype(complex)
                 - 1j * self.q[:, None, None] * np.diag(self.vx)[None])
            self._pre = Compact(A[None], self)
        return self._pre

    def fourier_precondition(self, rvec):
        f = lambda a: np.moveaxis(np.fft.rfft(a, axis=-1), -1, 0)  # noqa: E731
        X = self.fourier_solver().solve(*(f(a) for a in self.split(rvec)))
        return np.fft.irfft(np.transpose(X, (2, 0, 1)), n=self.N,
                            axis=-1).ravel()

    def preconditioner(self):
        return LinearOperator((self.size, self.size),
                              matvec=self.fourier_precondition, dtype=float)


def _householder(S):
    """Batched Householder QR of ``S`` (nb, n, c), vectorised over the
    batch: ``Qh`` (nb, n, n) unitary with ``Qh @ S = R`` upper triangular."""
    nb, n, c = S.shape
    R = S.copy()
    Qh = np.broadcast_to(np.eye(n, dtype=S.dtype), (nb, n, n)).copy()
    for j in range(c):
        x = R[:, j:, j]
        nx = np.sqrt(np.sum(np.abs(x) ** 2, axis=1))
        x0 = x[:, 0]
        ph = np.where(x0 == 0, 1.0, x0 / np.where(x0 == 0, 1.0, np.abs(x0)))
        v = x.copy()
        v[:, 0] = x0 + ph * nx
        nv = np.sqrt(np.sum(np.abs(v) ** 2, axis=1))
        v = v / np.where(nv == 0, 1.0, nv)[:, None]
        vh = np.conj(v)
        R[:, j:, :] -= 2.0 * v[:, :, None] * (vh[:, None, :] @ R[:, j:, :])
        Qh[:, j:, :] -= 2.0 * v[:, :, None] * (vh[:, None, :] @ Qh[:, j:, :])
    return Qh, R


def _triangular_inverse(R):
    """Inverse of the batched upper-triangular ``R`` (nb, c, c)."""
    nb, c, _ = R.shape
    X = np.zeros_like(R)
    eye = np.eye(c, dtype=R.dtype)
    for i in range(c - 1, -1, -1):
        X[:, i, :] = (eye[i] - (R[:, i:i + 1, i + 1:] @ X[:, i + 1:, :])[:, 0]
                      ) / R[:, i, i, None]
    return X


class Compact:
    """Batched orthogonal compactification of staircase systems in z.

    Per batch member (a Fourier mode or an x column) and node ``k`` the
    matrix ``A_k`` (``A`` of shape ``(K + 1 or 1, nb, 6, 6)``) enters the
    lateral rows ``A_k[lat] X_k`` and the trapezoid rows
    ``Cd (X_{k+1} - X_k)/ds - (zp_{k+1} A_{k+1}[d] X_{k+1} + zp_k A_k[d]
    X_k)/2``; ``X_0[top]`` and ``X_K[bot]`` are given.
    """

    def __init__(self, A, disc):
        K, ds, zp = disc.K, disc.ds, disc.zp
        d, lat = disc.dif, disc.lat
        nb = A.shape[1]
        m, nl = len(disc.top), len(lat)
        r = m + nl
        dt = np.result_type(A.dtype, float)
        At = lambda k: A[k if A.shape[0] > 1 else 0]  # noqa: E731
        Cd = np.diag(disc.vz)[d][None]
        Stop = np.zeros((nb, m, 6), dtype=dt)
        Stop[:, np.arange(m), disc.top] = 1.0
        E = np.concatenate([Stop, At(0)[:, lat]], axis=1)
        st = dt
        self.Qh = np.empty((K, nb, r + 6, r + 6), dtype=st)
        self.Rinv = np.empty((K, nb, 6, 6), dtype=st)
        self.G = np.empty((K, nb, 6, 6), dtype=st)
        zeros_r = np.zeros((nb, r, 6), dtype=dt)
        zeros_l = np.zeros((nb, nl, 6), dtype=dt)
        for k in range(K):
            A0, A1 = At(k), At(k + 1)
            Wl = np.concatenate([-Cd / ds - 0.5 * zp[k] * A0[:, d], zeros_l], axis=1)
            Wr = np.concatenate([Cd / ds - 0.5 * zp[k + 1] * A1[:, d],
                                 A1[:, lat]], axis=1)
            Qhk, Rk = _householder(np.concatenate([E, Wl], axis=1))
            T = Qhk @ np.concatenate([zeros_r, Wr], axis=1)
            self.Qh[k] = Qhk
            self.Rinv[k] = _triangular_inverse(Rk[:, :6, :])
            self.G[k] = T[:, :6]
            E = T[:, 6:]
        Sbot = np.zeros((nb, len(disc.bot), 6), dtype=dt)
        Sbot[:, np.arange(len(disc.bot)), disc.bot] = 1.0
        self.Finv = np.linalg.inv(np.concatenate([E, Sbot], axis=1))
        self.K, self.nb, self.dtype = K, nb, dt

    def solve(self, top, inter, latr, bot):
        """Batch-first right-hand sides -> ``X`` of shape (K + 1, nb, 6)."""
        K, dt = self.K, np.result_type(self.dtype, top.dtype)
        mv = lambda M, v: np.matmul(M, v[..., None])[..., 0]  # noqa: E731
        e = np.concatenate([top, latr[:, :, 0]], axis=1)
        H = np.empty((K, self.nb, 6), dtype=dt)
        for k in range(K):
            y = mv(self.Qh[k], np.concatenate([e, inter[:, :, k],
                                               latr[:, :, k + 1]], axis=1))
            H[k] = y[:, :6]
            e = y[:, 6:]
        X = np.empty((K + 1, self.nb, 6), dtype=dt)
        X[K] = mv(self.Finv, np.concatenate([e, bot], axis=1))
        for k in range(K - 1, -1, -1):
            X[k] = mv(self.Rinv[k], H[k] - mv(self.G[k], X[k + 1]))
        return X


def gmres(A, M, b, *, rtol, restart=40, maxrestarts=10):
    """Right-preconditioned restarted GMRES (classical Gram-Schmidt twice,
    BLAS-2 per iteration): ``A(M(y)) = b``, returns ``(x, iterations,
    converged)`` with ``||b - A x|| <= rtol ||b||``."""
    n = b.size
    x = np.zeros(n)
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return x, 0, True
    r, its = b.copy(), 0
    V = np.empty((restart + 1, n))
    for _ in range(maxrestarts):
        beta = float(np.linalg.norm(r))
        if beta <= rtol * bnorm:
            return x, its, True
        V[0] = r / beta
        H = np.zeros((restart + 1, restart))
        e1 = np.zeros(restart + 1)
        e1[0] = beta
        for j in range(restart):
            w = A(M(V[j]))
            h = V[:j + 1] @ w
            w -= h @ V[:j + 1]
            h2 = V[:j + 1] @ w
            w -= h2 @ V[:j + 1]
            H[:j + 1, j] = h + h2
            H[j + 1, j] = hn = float(np.linalg.norm(w))
            its += 1
            y, *_ = np.linalg.lstsq(H[:j + 2, :j + 1], e1[:j + 2], rcond=None)
            res = float(np.linalg.norm(H[:j + 2, :j + 1] @ y - e1[:j + 2]))
            if hn == 0.0 or res <= rtol * bnorm:
                break
            V[j + 1] = w / hn
        x = x + M(y @ V[:j + 1])
        r = b - A(x)
        if float(np.linalg.norm(r)) <= rtol * bnorm * 1.01:
            return x, its, True
    return x, its, False


def newton(disc, u0, t, *, tol, scale, maxiter=12, report=None):
    """Newton's method for ``disc.residual(u, t) = 0`` from ``u0``; each step
    by GMRES preconditioned by the linear theory about P*.

    Returns ``(u, newton_its, linear_its, converged)``; gives up (not
    converged) when a step grows or is not finite.  ``report(it, step)`` is
    called after every step.
    """
    u = u0.copy()
    lin = 0
    prev = np.inf
    for it in range(1, maxiter + 1):
        F = disc.residual(u, t)
        du, count, _ = gmres(disc.jacobian(u).matvec,
                             disc.fourier_precondition, -F, rtol=1e-5)
        lin += count
        if not np.all(np.isfinite(du)):
            return u, it, lin, False
        step = float(np.max(np.abs(du)))
        if step > prev:
            return u, it, lin, False
        u = u + du.reshape(disc.shape)
        if report is not None:
            report(it, step)
        if step <= tol * scale:
            return u, it, lin, True
        prev = step
    return u, maxiter, lin, False


def continuation(disc, *, tol, scale, seed=None, report=None, tmin=1e-3):
    """Solve at ``t = 1`` (the full load) by continuation in the amplitude
    factor ``t`` from the background ``u = 0`` at ``t = 0``.

    ``seed``: a guess at ``t = 1`` (from a coarser grid), tried first.
    Each continuation step is seeded by the last solution scaled by
    ``t / t_last``; the step doubles after an easy Newton solve (<= 4
    steps) and halves after a failure.  Returns ``(u, t_reached,
    newton_its, linear_its, steps)``; ``t_reached < 1`` when a step below
    ``tmin`` failed.  ``report(t_target, t_reached, it, step)`` after every
    Newton step.
    """
    nits = lits = steps = 0
    t = 0.0

    def attempt(u0, tn):
        nonlocal nits, lits, steps
        un, it, li, ok = newton(disc, u0, tn, tol=tol, scale=scale,
                                report=None if report is None else
                                (lambda i, s: report(tn, t, i, s)))
        nits += it
        lits += li
        steps += 1
        return un, ok and bool(np.all(disc.Pstar[:, None, None] + un
                                      > -tol * scale)), it

    if seed is not None:
        u, ok, _ = attempt(seed, 1.0)
        if ok:
            return u, 1.0, nits, lits, steps
    u, dt = np.zeros(disc.shape), 1.0
    while t < 1.0:
        tn = min(1.0, t + dt)
        un, ok, it = attempt(u * (tn / t) if t > 0 else u, tn)
        if ok:
            u, t = un, tn
            if it <= 4:
                dt *= 2.0
        else:
            dt *= 0.5
            if dt < tmin:
                break
    return u, t, nits, lits, steps


def sparse_jacobian(disc, u, order=4):
    """The Newton matrix with ``d_x`` by periodic central differences
    (``order`` 2 or 4) as a CSC matrix: the straightforward method of the
    benchmark (``xderiv="fd4"``, Newton with a sparse direct solver)."""
    from scipy.sparse import coo_matrix
    K, N = disc.K, disc.N
    Jac = boltzmann_jacobian(disc.Pstar[:, None, None] + u)
    idx = np.arange(6 * (K + 1) * N).reshape(6, K + 1, N)
    h = disc.L / N
    if order == 2:
        sten = [(1, 0.5 / h), (-1, -0.5 / h)]
    else:
        sten = [(1, 8 / (12 * h)), (-1, -8 / (12 * h)), (2, -1 / (12 * h)),
                (-2, 1 / (12 * h))]
    rows, cols, vals = [], [], []

    def add(r, c, v):
        r, c, v = np.broadcast_arrays(r, c, v)
        rows.append(r.ravel()); cols.append(c.ravel()); vals.append(v.ravel())

    row0 = 0
    m, nd, nl = len(disc.top), len(disc.dif), len(disc.lat)
    j = np.arange(N)
    # top
    rt = row0 + np.arange(m * N).reshape(m, N)
    add(rt, idx[disc.top, 0], 1.0)
    row0 += m * N
    # F rows at nodes: sum_m Jac[n,m] u_m - vx_n Dx u_n
    def F_terms(r, n, ks, w):
        # r: (len(ks), N) rows; n: direction; ks: nodes; w: (len(ks),) weight
        for mm in range(6):
            add(r, idx[mm][ks][:, :], w[:, None] * Jac[n, mm][ks])
        if disc.vx[n] != 0.0:
            for s, c in sten:
                add(r, idx[n][ks][:, (j + s) % N], -w[:, None] * disc.vx[n] * c)
    for i, n in enumerate(disc.dif):
        r = row0 + i * K * N + np.arange(K * N).reshape(K, N)
        k = np.arange(K)
        add(r, idx[n][k + 1], disc.vz[n] / disc.ds)
        add(r, idx[n][k], -disc.vz[n] / disc.ds)
        F_terms(r, n, k + 1, -0.5 * disc.zp[k + 1])
        F_terms(r, n, k, -0.5 * disc.zp[k])
    row0 += nd * K * N
    for i, n in enumerate(disc.lat):
        r = row0 + i * (K + 1) * N + np.arange((K + 1) * N).reshape(K + 1, N)
        F_terms(r, n, np.arange(K + 1), np.ones(K + 1))
    row0 += nl * (K + 1) * N
    rb = row0 + np.arange(len(disc.bot) * N).reshape(-1, N)
    add(rb, idx[disc.bot, K], 1.0)
    A = coo_matrix((np.concatenate(vals), (np.concatenate(rows),
                                           np.concatenate(cols))),
                   shape=(disc.size, disc.size))
    return A.tocsc()


def newton_direct(disc, *, tol, scale, maxiter=30):
    """Newton's method with a generic sparse LU (``scipy.sparse.linalg.splu``)
    per step, for the ``xderiv="fd4"`` discretisation (benchmark baseline).
    Plain continuation: amplitude steps of 1/4."""
    from scipy.sparse.linalg import splu
    u = np.zeros(disc.shape)
    its = 0
    for t in (0.25, 0.5, 0.75, 1.0):
        for _ in range(maxiter):
            F = disc.residual(u, t)
            du = splu(sparse_jacobian(disc, u, order=4)).solve(-F)
            u = u + du.reshape(disc.shape)
            its += 1
            if np.max(np.abs(du)) <= tol * scale:
                break
    return u, its
