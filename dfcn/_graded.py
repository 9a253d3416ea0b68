"""Graded Gauss-Kronrod wavenumber rule for the response near ``p = 1``.

Close to the isotropic point the slow pair changes form at ``q ~ c / D``
(from ``-D q^2 + i c q``, Eq. kab, to ``~ -|q|``), so the integrand of
Eq. responseform has structure on that scale near ``q = 0`` and the field
has tails of range ``D / c`` (algebraic at ``p = 1``).  A trapezoid rule
aliases those tails unless its step is ``~ c / D``.  Here the half-line
integral

    p(x, z) = (1/pi) Re int_0^q_cut exp(i q x) Q(q, z) dq

is done by composite 21-point Gauss-Kronrod panels on dyadic breakpoints:
geometric panels ``[2^-(j+2), 2^-j]`` from ``2^-m0 <= delta / 4``
(``delta = c / D``; at ``p = 1`` there is no such scale: the integrand is
analytic on the closed half-line) up to a coarse uniform width set by the
phase ``q (|x| + s z)``, then uniform panels up to the cut; panels are
split where a proxy of their error (``|K21 - G10|`` at the ends and middle
of the x range) exceeds their share of the tolerance.  There is no periodic
image, so the error is the quadrature error on the panels plus the
truncation beyond ``q_cut`` plus rounding; the first is estimated by the
global ``|K21 - G10|`` (at every ``x`` asked for, on the same nodes, as one
more row of the sums), the second by the doubled envelope tail (samples at
the panel nodes and at the dyadic ``q = 2^e`` beyond), the third includes
the eigen-data's ``eps ||M|| / sep``.  Where the global estimate misses, every
panel is split once more (at most twice).  Every breakpoint is dyadic, so
the eigen-data of a panel are computed once and shared by all depths.
"""

from __future__ import annotations

import math

import numpy as np

from ._floats import EPS as _EPS  # noqa: E402

# Gauss-Kronrod 21 / Gauss 10 on [-1, 1] (QUADPACK's qk21).
_XK = np.array([
    0.995657163025808080735527280689003, 0.973906528517171720077964012084452,
    0.930157491355708226001207180059508, 0.865063366688984510732096688423493,
    0.780817726586416897063717578345042, 0.679409568299024406234327365114874,
    0.562757134668604683339000099272694, 0.433395394129247190799265943165784,
    0.294392862701460198131126603103866, 0.148874338981631210884826001129720,
    0.0])
_WK = np.array([
    0.011694638867371874278064396062192, 0.032558162307964727478818972459390,
    0.054755896574351996031381300244580, 0.075039674810919952767043140916190,
    0.093125454583697605535065465083366, 0.109387158802297641899210590325805,
    0.123491976262065851077958109831074, 0.134709217311473325928054001771707,
    0.142775938577060080797094273138717, 0.147739104901338491374841515972068,
    0.149445554002916905664936468389821])
# Gauss weights on the odd-indexed Kronrod nodes (0.9739.., 0.8650.., ...).
_WG = np.array([0.0, 0.066671344308688137593568809893332, 0.0,
                0.149451349150580593145776339657697, 0.0,
                0.219086362515982043995534934228163, 0.0,
                0.269266719309996355091226921569469, 0.0,
                0.295524224714752870173892994651338, 0.0])
T21 = np.r_[-_XK[:-1], _XK[::-1]]            # ascending, 21 nodes
WK21 = np.r_[_WK[:-1], _WK[::-1]]
WG21 = np.r_[_WG[:-1], _WG[::-1]]

# Gauss-Legendre 10-point error constant on [-1, 1]: 2^21 (10!)^4 / (21 (20!)^3).
_G10_ERR = 2.0 ** 21 * math.factorial(10) ** 4 / (21 * math.factorial(20) ** 3)
MAX_NODES = 200_000          # wavenumber nodes of one depth (budget)
_XCHUNK = 2_000_000          # complex entries of one block of exp(i q x)


def breakpoints(m0, k, level, q_end):
    """Dyadic panel edges ``0, 2^-m0, ..., 2^-k, 2 * 2^-k, ..., q_end``,
    every panel then split in ``2^level`` equal parts.

    ``m0 >= k``, ``m0 - k`` even: geometric panels ``[2^-(j+2), 2^-j]``
    (ratio 4) below the uniform width ``2^-k``; ``q_end`` is a multiple of
    ``2^-k``.
    """
    h = 2.0 ** -k
    geo = 2.0 ** -np.arange(m0, k, -2, dtype=float)      # 2^-m0 .. 2^-(k+2)
    n = int(round(q_end / h))
    uni = h * np.arange(1, n + 1)
    e = np.r_[0.0, geo, uni]
    if level:
        t = np.arange(2 ** level) / 2.0 ** level
        e = np.r_[(e[:-1, None] + np.diff(e)[:, None] * t).ravel(), e[-1]]
    return e


def nodes(edges):
    """Kronrod nodes and the K21, G10 weights on the panels ``edges``:
    arrays of shape (npanel, 21)."""
    a, b = edges[:-1, None], edges[1:, None]
    half = 0.5 * (b - a)
    return 0.5 * (a + b) + half * T21, half * WK21, half * WG21


def _phase_blocks(x):
    """``x = base[i] + step[j]`` on a uniform grid (blocks of about
    ``sqrt(len(x))``), or ``None`` for scattered points."""
    n = x.size
    if n < 64:
        return None
    dx = (x[-1] - x[0]) / (n - 1)
    grid = x[0] + np.arange(n) * dx
    if not (dx > 0 and np.all(np.abs(x - grid) <= 4 * _EPS * np.abs(x).max())):
        return None
    b = int(math.ceil(math.sqrt(n)))
    nb = -(-n // b)
    return x[0] + (b * dx) * np.arange(nb), dx * np.arange(b), n


def fourier_sum(a, q, x):
    """``Re sum_k a_k exp(i q_k x)`` over the last axis of ``a`` (..., N),
    at the points ``x``: shape (..., len(x)).

    Uniform ``x``: ``exp(i q x) = exp(i q base) exp(i q step)`` from two
    tables of ``~ sqrt(len(x))`` columns and one matrix product; otherwise
    ``exp(i q x)`` in blocks.  The phases carry the rounding
    ``~ eps q |x|`` (the callers' noise term).
    """
    shape, N = a.shape[:-1], a.shape[-1]
    a = a.reshape(-1, N)
    blocks = _phase_blocks(x)
    if blocks is not None:
        base, step, n = blocks
        # Re(A T2) = [Re A, -Im A] @ [Re T2; Im T2]: one real product.
        ph = np.outer(q, step)
        T2 = np.concatenate([np.cos(ph), np.sin(ph)])        # (2N, b)
        out = np.empty((a.shape[0], base.size * step.size))
        per = max(1, _XCHUNK // max(1, a.shape[0] * N))
        for s in range(0, base.size, per):
            T1 = np.exp(1j * np.outer(base[s:s + per], q))   # (c, N)
            A = (T1[:, None, :] * a[None]).reshape(-1, N)    # (c * rows, N)
            F = (np.concatenate([A.real, -A.imag], axis=1) @ T2).reshape(
                T1.shape[0], a.shape[0], step.size)
            out[:, s * step.size:(s + T1.shape[0]) * step.size] = \
                F.transpose(1, 0, 2).reshape(a.shape[0], -1)
        return out[:, :n].reshape(shape + (n,))
    out = np.empty((a.shape[0], x.size))
    per = max(1, _XCHUNK // max(N, 1))
    for s in range(0, x.size, per):
        out[:, s:s + per] = (a @ np.exp(1j * np.outer(q, x[s:s + per]))).real
    return out.reshape(shape + (x.size,))


class PanelStore:
    """Eigen-data ``kappa``, ``B = V c`` and the stress moduli on the
    Kronrod nodes of dyadic panels, fetched in one call per request."""

    def __init__(self, modes, moduli):
        self._modes = modes          # q (n,) -> kappa (n, m), B (n, 6, m), cond (n,)
        self._moduli = moduli        # B (..., 6, m) -> (..., 3, m)
        self._data = {}              # (a, b) -> (kappa, B, absS) on 21 nodes
        self._samples = {}           # q -> (kappa, B, absS), envelope samples

    def panels(self, edges, extra=()):
        """kappa (np, 21, m), B (np, 21, 6, m), absS (np, 21, 3, m) and the
        eigenvector conditioning (np, 21) on the panels ``edges``; the
        envelope samples ``extra`` in the same call."""
        keys = list(zip(edges[:-1].tolist(), edges[1:].tolist()))
        new = [kk for kk in dict.fromkeys(keys) if kk not in self._data]
        xs = [float(v) for v in extra if float(v) not in self._samples]
        if new or xs:
            e = np.array(new).reshape(-1, 2)
            qn = (0.5 * (e[:, :1] + e[:, 1:])
                  + 0.5 * (e[:, 1:] - e[:, :1]) * T21).ravel()
            kappa, B, cond = self._modes(np.r_[qn, xs])
            S = self._moduli(B)
            nn = qn.size
            for i, kk in enumerate(new):
                sl = slice(21 * i, 21 * i + 21)
                self._data[kk] = (kappa[sl], B[sl], S[sl], cond[sl])
            for j, v in enumerate(xs):
                self._samples[v] = (kappa[nn + j], B[nn + j], S[nn + j])
        d = [self._data[kk] for kk in keys]
        return tuple(np.stack([t[i] for t in d]) for i in range(4))

    def samples(self, qs):
        """Re kappa (n, m) and the moduli (n, 3, m) at stored samples."""
        d = [self._samples[float(v)] for v in qs]
        if not d:
            m = next(iter(self._data.values()))[0].shape[-1]
            return np.empty((0, m)), np.empty((0, 3, m))
        return (np.stack([t[0].real for t in d]),
                np.stack([t[2] for t in d]))


class GradedRule:
    """The graded rule of one solver (module docstring).

    Parameters
    ----------
    store : PanelStore
    w_sig : ndarray (3, 6)
        Stress weights (Eq. stresstensor).
    delta : float
        ``c / D`` of the slow pair (0 at ``p = 1``): the scale of the
        integrand's structure near ``q = 0``.
    e_top : int
        Beyond ``2^e_top`` the load's transform is negligible (``1e-312``).
    model : callable
        ``model(q, z) -> (nz, nq)`` a priori envelope (only to start the
        panels; the tails are checked on the computed envelope).
    slope : float
        ``max |vx_n / vz_n|`` over the downward directions: at large ``q``
        the decaying modes carry the phase ``-q vx_n / vz_n z``.
    """

    def __init__(self, store, w_sig, delta, e_top, model, slope):
        self.store = store
        self.w_sig = w_sig
        self.delta = delta
        self.e_top = e_top
        self.model = model
        self.slope = slope

    def widths(self, x, z):
        """Uniform panel level ``k`` (width ``2^-k``) per depth: on a panel
        the phase ``q (|x| + s z + 1)`` (``s`` the slope) changes by at
        most 32 (the G10 error of ``exp(i t s)`` on ``|s| <= 1``,
        ``2^21 (10!)^4 / (21 (20!)^3) t^20``, is ``O(1)`` at ``t = 16``) and
        ``2^-k <= 4``: a coarse start, the panels are split where their
        error proxy asks for it (:meth:`_adapt`)."""
        xabs = float(np.abs(x).max()) if x.size else 0.0
        omega = xabs + self.slope * z + 1.0
        return np.maximum(-2, np.ceil(np.log2(omega / 32.0))).astype(int)

    def first_level(self, k):
        """``m0``: the geometric panels reach ``2^-m0 <= delta / 4``."""
        if self.delta <= 0:
            return k
        m0 = max(k, math.ceil(math.log2(4.0 / self.delta)))
        return m0 + (m0 - k) % 2

    def a_priori_end(self, z, k, rtol):
        """A first cut-off per depth (multiple of ``2^-k``): the model
        envelope's tail below ``1e-2 rtol`` of its integral."""
        Q = np.geomspace(1e-6, 2.0 ** self.e_top, 600)
        E = self.model(Q, z)                                   # (nz, nq)
        seg = 0.5 * (E[:, 1:] + E[:, :-1]) * np.diff(Q)
        tail = np.zeros_like(E)
        tail[:, :-1] = np.cumsum(seg[:, ::-1], axis=1)[:, ::-1]
        ok = tail <= 1e-2 * rtol * tail[:, :1]
        q = np.where(ok.any(axis=1), Q[np.argmax(ok, axis=1)], Q[-1])
        h = 2.0 ** -k
        return np.maximum(np.ceil(1.1 * q / h), 4) * h

    def evaluate(self, x, z, rtol, zz_only, probe, fail):
        """Fields and error terms at points ``x`` (1-D), depths ``z``.

        ``probe(z) -> (nz, np)`` x positions of the scale probes (the core of
        the response); ``fail(i, nodes)`` raises for the node budget.
        Returns ``P (nf, nz, nx)``, ``quad``, ``tail``, ``noise``, ``scale``
        (per depth, absolute), ``dq`` (widest panel used), ``q_cut``.
        """
        nz = z.size
        nf = 1 if zz_only else 6
        P = np.empty((nf, nz, x.size))
        quad, tail, noise = np.zeros(nz), np.zeros(nz), np.zeros(nz)
        scale, dq, qcut = np.zeros(nz), np.zeros(nz), np.zeros(nz)
        k = self.widths(x, z)
        xp = probe(z)
        # Where the proxy of the panel errors is taken: the ends of the x
        # asked for (the largest phases), their middle and the probes.
        xt = np.r_[x.min(), x.max(), 0.5 * (x.min() + x.max())] if x.size \
            else np.zeros(1)
        xabs = float(np.abs(x).max()) if x.size else 0.0
        level = np.zeros(nz, int)
        todo = np.arange(nz)
        for _ in range(3):
            # Depths in chunks (bounded memory); the panels are shared
            # through the store.
            keys = k[todo] * 16 + level[todo]
            for key in np.unique(keys):
                grp = todo[keys == key]
                kk, lv = int(k[grp[0]]), int(level[grp[0]])
                qe_all = self.a_priori_end(z[grp], kk, rtol)
                m0 = int(self.first_level(kk))
                nodes0 = 21 * (breakpoints(m0, kk, lv, float(qe_all.max())).size - 1)
                step = max(1, min(256, 400_000 // nodes0))
                for s in range(0, grp.size, step):
                    sel = grp[s:s + step]
                    edges = breakpoints(m0, kk, lv, float(qe_all[s:s + step].max()))
                    out = self._adapt(edges, kk, x, xt, z[sel], xp[sel], xabs,
                                      zz_only, rtol,
                                      lambda i, n, sel=sel: fail(sel[i], n))
                    (P[:, sel], quad[sel], tail[sel], noise[sel], scale[sel],
                     qcut[sel], dq[sel]) = out
            # The global |K21 - G10| above its share (the proxies missed):
            # every panel split once more.
            target = rtol * scale
            bad = (quad + tail + noise > target) & (quad > 0.5 * target) & \
                (quad > 4 * noise)
            todo = np.flatnonzero(bad)
            if todo.size == 0:
                break
            level[todo] += 1
        return P, quad, tail, noise, scale, dq, qcut

    def _adapt(self, edges, k, x, xt, z, xp, xabs, zz_only, rtol, fail):
        """Panels for the depths ``z`` of one start, refined and extended
        until the tail and the proxy of every panel's error are within
        ``rtol``; then the sums on every ``x`` with the global estimate."""
        thr = np.full(z.size, np.nan)
        for it in range(10):
            if 21 * (edges.size - 1) > MAX_NODES:
                fail(0, 21 * (edges.size - 1))
            top = 2.0 ** np.arange(math.floor(math.log2(edges[-1])) + 1,
                                   self.e_top + 1)
            d = self._data(edges, top, z, zz_only)
            cut, T, short, scale = self._cut(d, edges, z, xp, thr, rtol)
            thr = 0.1 * rtol * scale
            if short.any():
                h = 2.0 ** -k
                q_new = math.ceil(1.6 * edges[-1] / h) * h
                edges = np.r_[edges, np.arange(edges[-1] / h + 1,
                                               q_new / h + 1) * h]
                continue
            err = self._proxy(d, xt, cut)                        # (nz, npan)
            # Each used panel gets its share (by width and by envelope mass)
            # of 0.3 rtol scale;
            # below 1e4 eps of the panel's envelope integral the difference
            # or of 100 eps cond (the eigenvectors' rounding, large near
            # q = 0 at p ~ 1, where the slow roots nearly meet) the
            # difference is rounding, which splitting cannot reduce.
            used = np.arange(edges.size - 1)[None] <= cut[:, None]
            Ip = (d["env"] * d["wk"]).reshape(z.size, -1, 21).sum(axis=2) / np.pi
            Ic = (np.abs(d["f"]).max(axis=1) * (d["wk"] * d["cond"])).reshape(
                z.size, -1, 21).sum(axis=2) / np.pi
            frac = 0.5 * (np.diff(edges)[None] / edges[cut + 1][:, None]
                          + Ip / np.maximum((Ip * used).sum(axis=1), 1e-300)[:, None])
            share = np.maximum(0.3 * rtol * scale[:, None] * frac,
                               1e4 * _EPS * Ip + 100 * _EPS * Ic)
            split = ((err > share) & used).any(axis=0)
            if (not split.any() or it == 9
                    or 21 * (edges.size - 1 + split.sum()) > MAX_NODES):
                break
            mid = 0.5 * (edges[:-1] + edges[1:])[split]
            edges = np.sort(np.r_[edges, mid])
        return self._sums(d, edges, cut, T, x, z, xp, xabs, zz_only)

    def _data(self, edges, top, z, zz_only):
        """Node data of the panels ``edges`` at depths ``z``."""
        kappa, B, S, cond = self.store.panels(edges, top)
        npan = edges.size - 1
        q, wk, wg = nodes(edges)
        q, wk, wg = q.ravel(), wk.ravel(), wg.ravel()
        N, m = q.size, kappa.shape[-1]
        kappa, B, S = kappa.reshape(N, m), B.reshape(N, 6, m), S.reshape(N, 3, m)
        rows = slice(0, 1) if zz_only else slice(None)
        e = np.exp(kappa[None] * z[:, None, None])                  # (nz, N, m)
        env = np.einsum("qsm,cqm->cqs", S[:, rows], np.abs(e)).max(axis=2)
        sre, sS = self.store.samples(top)
        Es = np.einsum("qsm,cqm->cqs", sS[:, rows],
                       np.exp(sre[None] * z[:, None, None])).max(axis=2)
        if zz_only:
            f = np.einsum("qm,cqm->cq", np.einsum("n,qnm->qm", self.w_sig[0], B),
                          e)[:, None]                                # (nz, 1, N)
            sg = f
        else:
            f = np.einsum("qnm,cqm->cnq", B, e)                     # (nz, 6, N)
            sg = np.einsum("sn,cnq->csq", self.w_sig, f)             # (nz, 3, N)
        return dict(q=q, wk=wk, wg=wg, npan=npan, env=env, Es=Es, top=top,
                    f=f, sg=sg, cond=cond.ravel())

    def _cut(self, d, edges, z, xp, thr, rtol):
        """Per depth: the last panel used (envelope tail below the target),
        the tails, whether the panels end too soon, and the scale
        (``max |sigma_zz|`` at the probes, all panels)."""
        nz, npan, q, wk = z.size, d["npan"], d["q"], d["wk"]
        Ip = (d["env"] * wk).reshape(nz, npan, 21).sum(axis=2)
        qs = np.r_[edges[-1], d["top"]]
        Ee = np.concatenate([d["env"][:, -1:], d["Es"]], axis=1)
        St = (0.5 * (Ee[:, 1:] + Ee[:, :-1]) * np.diff(qs)).sum(axis=1)
        after = np.cumsum(Ip[:, ::-1], axis=1)[:, ::-1]
        T = (2 / np.pi) * (np.concatenate([after[:, 1:], np.zeros((nz, 1))],
                                          axis=1) + St[:, None])
        ph = np.exp(1j * q[None, :, None] * xp[:, None, :])
        scale = np.abs(np.einsum("cq,cqp->cp", d["sg"][:, 0] * (wk / np.pi),
                                 ph).real).max(axis=1)
        th = np.where(np.isnan(thr), 0.1 * rtol * scale, thr)
        ok = T <= th[:, None]
        cut = np.where(ok.any(axis=1), np.argmax(ok, axis=1), npan - 1)
        return cut, T, ~ok[:, -1], scale

    def _proxy(self, d, xt, cut):
        """``max |K21 - G10|`` of each panel's stresses at the points ``xt``,
        shape (nz, npan)."""
        q, npan = d["q"], d["npan"]
        dw = (d["wk"] - d["wg"]) / np.pi
        ph = np.exp(1j * np.outer(q, xt))                           # (N, nt)
        a = (d["sg"] * dw)[..., None] * ph                          # (nz, ns, N, nt)
        nz, ns = a.shape[:2]
        per = np.abs(a.reshape(nz, ns, npan, 21, -1).sum(axis=3).real)
        return per.max(axis=(1, 3))

    def _sums(self, d, edges, cut, T, x, z, xp, xabs, zz_only):
        """Fields, the global ``|K21 - G10|`` at every ``x``, tails, rounding
        and scale with the panels ``edges`` cut at ``cut``."""
        q, wk, wg, npan = d["q"], d["wk"], d["wg"], d["npan"]
        f, sg, env = d["f"], d["sg"], d["env"]
        nz = z.size
        nf = f.shape[1]
        i = np.arange(nz)
        tail = T[i, cut]
        qcut = edges[cut + 1]
        widest = np.array([np.diff(edges[:c + 2]).max() for c in cut])
        nu = 21 * (int(cut.max()) + 1)
        mask = np.repeat(np.arange(npan)[None] <= cut[:, None], 21, axis=1)[:, :nu]
        wkm = np.where(mask, wk[:nu] / np.pi, 0.0)
        wdm = np.where(mask, (wk[:nu] - wg[:nu]) / np.pi, 0.0)
        P = np.empty((nf, nz, x.size))
        quad, scale, noise = np.empty(nz), np.empty(nz), np.empty(nz)
        per = max(1, 4_000_000 // (nu * max(1, x.size // 64 + 1)))
        for s in range(0, nz, per):
            sl = slice(s, s + per)
            c = z[sl].size
            a = np.concatenate([f[sl, :, :nu] * wkm[sl, None],
                                sg[sl, :, :nu] * wdm[sl, None]], axis=1)
            out = fourier_sum(a, q[:nu], x)                          # (c, nr, nx)
            P[:, sl] = out[:, :nf].swapaxes(0, 1)
            quad[sl] = np.abs(out[:, nf:]).reshape(c, -1).max(axis=1)
            szz = out[:, 0] if nf == 1 else np.einsum("n,cnx->cx", self.w_sig[0],
                                                       out[:, :6])
            ph = np.exp(1j * q[None, :nu, None] * xp[sl, None, :])
            pr = np.einsum("cq,cqp->cp", sg[sl, 0, :nu] * wkm[sl], ph).real
            scale[sl] = np.maximum(np.abs(szz).max(axis=1), np.abs(pr).max(axis=1))
            l1 = np.abs(a[:, :nf]).sum(axis=2).max(axis=1)
            # Rounding: of the phases and sums; of V c (100 eps of the
            # envelope); of the decaying subspace (eps cond of the field).
            lb = (env[sl, :nu] * wkm[sl]).sum(axis=1)
            lc = (np.abs(f[sl, :, :nu]).max(axis=1) * wkm[sl]
                  * d["cond"][:nu]).sum(axis=1)
            noise[sl] = _EPS * ((2 * qcut[sl] * xabs + 32) * l1 + 100 * lb + lc)
        return P, quad, tail, noise, scale, qcut, widest
