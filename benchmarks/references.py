"""High-precision references for the speed-against-error benchmark.

Everything here is computed from the paper's equations in mpmath, without
importing :mod:`dfcn` (the solvers under test) at all:

* **Slab** (horizontal star, symmetric entering densities, Sec. 3): the
  closed forms of Eq. solns written in their plain textbook form,
  ``P1 = G/2 - gamma tanh(K gamma (z - C))`` (type I) and
  ``P1 = G/2 + g tan(K g (z - C))`` (type III), ``K = 2 G / ((1 + G) sqrt 3)``,
  with ``G`` found by bracketed root finding on the boundary conditions
  ``P1(0) = a``, ``P3(d) = b`` at a working precision large enough that
  ``exp(2 K gamma d)`` is represented (about 1600 digits at ``d = 1e3``).
  ``P2`` follows from Eq. hp2.
* **Spectrum** (Sec. 4, Sec. 5.1): the Jacobian of Eq. discretemaster at the
  fixed point, ``A = J - i q diag(vx)``, the horizontal (``vz = 0``) rows
  eliminated in mpmath, ``M = C^-1 (A_rr - A_rl A_ll^-1 A_lr)`` and
  ``mpmath.eig`` at 40 digits.
* **Response** (Eq. responseform, Fig. hhresponse): ``sigma_zz(x, z) =
  (1/pi) Re int_0^inf e^{iqx} sum_n vz_n^2 Q_n(q, z) dq`` with ``Q = V
  diag(exp(kappa z)) c``, ``V_top c = (load transform)``, the mpmath
  eigen-solve at every node of a composite Gauss-Legendre rule (20 nodes per
  panel; panels short enough that the phase changes by less than ~6 rad and
  no wider than ``0.5 + 0.1 q``), cut where the integrand's bound falls below
  1e-30 of its peak; at a few ``x`` per depth.  The same construction in
  double precision, on a twice finer rule of order 24 and at all 1000 ``x``
  points, is :func:`response_reference_double`; the benchmark validates it
  against the stored mpmath values in every run and reports the largest
  difference (about 1e-15 of max |sigma_zz| at z <= 10, 5e-13 at z = 1e3:
  the double eigen-solve's ``eps ||M|| z``).  For the narrow load (width
  0.01, z = 0.01, q up to ~3e3) it agreed with mpmath to 2e-16.

Run ``python benchmarks/references.py`` to regenerate
``benchmarks/references.json`` (about two minutes); ``run.py`` reads that
file (``run.py --refresh-references`` regenerates it first).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import mpmath as mp
import numpy as np

HERE = Path(__file__).resolve().parent
JSON_PATH = HERE / "references.json"
DPS = 40

# ----------------------------------------------------------------------------
# Cases (shared with run.py so that the stored references and the timed runs
# always refer to the same inputs).
# ----------------------------------------------------------------------------
SLAB_CASES = {
    # name: (a = P1(0), b = P3(d))
    "I": (3.0, 3.0),      # B = ab > 1: tanh branch, transition at d/2
    "III": (0.5, 0.25),   # a, b < 1: tan branch, power-law boundary layers
}
SLAB_DEPTHS = (1.0, 10.0, 100.0, 1000.0)
SLAB_NZ = 201

SPECTRUM_CASES = {"horizontal": 3.0, "vertical": 2.0}
SPECTRUM_Q = tuple(float(q) for q in np.geomspace(1e-3, 1e3, 13))

RESPONSE_P = 3.0
RESPONSE_WIDTH = math.sqrt(0.4)          # the paper's a_j = exp(-q^2/10)
RESPONSE_DEPTHS = (0.1, 1.0, 10.0, 100.0, 1000.0)
RESPONSE_NX = 1000
# Eq. hab at p = 3 (closed form, only used to place the x window).
_D_HAB = 4.0 / (math.sqrt(3.0) * (RESPONSE_P ** 2 - RESPONSE_P ** -2))
_C_HAB = 1.0 / math.sqrt(3.0)


def slab_z(d, nz=SLAB_NZ):
    """Evaluation depths of a slab case: uniform, both faces included."""
    return np.linspace(0.0, d, nz)


def response_x(z, nx=RESPONSE_NX):
    """The x window at depth z: both peaks (x = +-c z) and their tails."""
    half = 3.0 + 1.2 * _C_HAB * z + 6.0 * math.sqrt(2.0 * _D_HAB * z)
    return np.linspace(-half, half, nx)


def response_mp_x(z):
    """The few x at which the mpmath response reference is evaluated."""
    xs = response_x(z)
    peak = _C_HAB * z
    cand = [0.0, peak, -peak + math.sqrt(2 * _D_HAB * z + 0.2), xs[-1] * 0.9]
    # Snap to grid points so the double reference can be compared directly.
    idx = sorted({int(np.argmin(np.abs(xs - c))) for c in cand})
    return idx


# ----------------------------------------------------------------------------
# Slab: Eq. solns in mpmath
# ----------------------------------------------------------------------------
def _bracketed_root(f, lo, hi, *, digits):
    """Root of ``f`` in ``[lo, hi]`` (sign change) to the working precision.

    Illinois (modified regula falsi) steps on a maintained bracket, with a
    bisection whenever two steps in a row fail to halve the bracket; the
    iteration stops when the bracket is narrower than ``10^-digits`` (times
    the size of the variable).
    """
    flo, fhi = f(lo), f(hi)
    if flo * fhi > 0:
        raise ArithmeticError("root not bracketed")
    tol = mp.mpf(10) ** (-digits) * (1 + abs(lo) + abs(hi))
    side, slow = 0, 0
    for _ in range(5000):
        width = abs(hi - lo)
        if width < tol:
            return (lo + hi) / 2
        if slow >= 2:
            x, slow = (lo + hi) / 2, 0
        else:
            x = hi - fhi * (hi - lo) / (fhi - flo)
            if not (min(lo, hi) < x < max(lo, hi)):
                x = (lo + hi) / 2
        fx = f(x)
        if fx == 0:
            return x
        if (fx > 0) == (flo > 0):
            lo, flo = x, fx
            if side == -1:
                fhi /= 2
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo /= 2
            side = 1
        slow = slow + 1 if abs(hi - lo) > width / 2 else 0
    raise ArithmeticError("no convergence")


def _slab_type_I(a, b, d):
    """G and C of the tanh branch; mp.dps must already be set."""
    a, b, d = mp.mpf(a), mp.mpf(b), mp.mpf(d)
    M = max(a, b)
    sqrt3 = mp.sqrt(3)

    def parts(eta):
        s = M + mp.exp(eta)
        G = s + 1 / s
        gam = (s - 1 / s) / 2
        K = 2 * G / ((1 + G) * sqrt3)
        return G, gam, K

    def f(eta):
        G, gam, K = parts(eta)
        return (mp.atanh((a - G / 2) / gam) + mp.atanh((b - G / 2) / gam)
                - K * gam * d)

    # G < a + b (P3 increases with depth): upper end of the bracket.
    sab = ((a + b) + mp.sqrt((a + b) ** 2 - 4)) / 2
    hi = mp.log(sab - M)
    lo = hi - 1
    while f(lo) <= 0:
        lo = 2 * lo - 1
    # f ~ -eta/2 + const: eta to DPS + 20 digits gives P to DPS digits.
    eta = _bracketed_root(f, lo, hi, digits=DPS + 20)
    G, gam, K = parts(eta)
    C = mp.atanh((a - G / 2) / gam) / (K * gam)
    return dict(G=G, C=C, gam=gam, K=K,
                P1=lambda z: G / 2 - gam * mp.tanh(K * gam * (z - C)))


def _slab_type_III(a, b, d):
    a, b, d = mp.mpf(a), mp.mpf(b), mp.mpf(d)
    sqrt3 = mp.sqrt(3)

    def parts(G):
        g = mp.sqrt(1 - G * G / 4)
        K = 2 * G / ((1 + G) * sqrt3)
        return g, K

    def f(G):
        g, K = parts(G)
        return (mp.atan((G / 2 - a) / g) + mp.atan((G / 2 - b) / g)
                - K * g * d)

    eps = mp.mpf(10) ** (-(mp.mp.dps - 5))
    # P(d) is very sensitive to G near G = 2 (tan near its pole): all digits.
    G = _bracketed_root(f, a + b + eps, 2 - eps, digits=mp.mp.dps - 20)
    g, K = parts(G)
    C = mp.atan((G / 2 - a) / g) / (K * g)
    return dict(G=G, C=C, g=g, K=K,
                P1=lambda z: G / 2 + g * mp.tan(K * g * (z - C)))


def slab_reference(kind, a, b, d, z):
    """Horizontal symmetric slab densities (P1, P2, P3) at depths ``z``.

    Returns a dict of float lists (rounded from >= 40 correct digits) and
    the constants ``G`` and ``C``.
    """
    if kind == "I":
        # ln(s - max(a, b)) ~ -2 K gamma d: that many digits must be carried.
        est = 2 * (2 / math.sqrt(3)) * max(a, b) * d / 2
        dps = int(est / math.log(10)) + 60
    else:
        dps = DPS + 40     # tan near its pole: digits are lost there
    with mp.workdps(dps):
        sol = (_slab_type_I if kind == "I" else _slab_type_III)(a, b, d)
        G = sol["G"]
        P1 = [sol["P1"](mp.mpf(float(zz))) for zz in z]
        P3 = [G - v for v in P1]
        P2 = [(G + u * v) / (1 + G) for u, v in zip(P1, P3)]
        # Check the boundary conditions at the working precision.
        assert abs(sol["P1"](mp.mpf(0)) - a) < mp.mpf(10) ** (-DPS)
        assert abs(G - sol["P1"](mp.mpf(d)) - b) < mp.mpf(10) ** (-DPS)
        return dict(kind=kind, a=a, b=b, d=d, G=float(G), C=float(sol["C"]),
                    z=[float(v) for v in z],
                    P1=[float(v) for v in P1], P2=[float(v) for v in P2],
                    P3=[float(v) for v in P3], dps=dps)


# ----------------------------------------------------------------------------
# Star, fixed point, reduced operator M(q) in mpmath
# ----------------------------------------------------------------------------
def mp_star(orientation):
    """theta, vz, vx (mpf lists) with exact zeros for horizontal directions."""
    phi = {"horizontal": -mp.pi / 6, "vertical": mp.mpf(0)}[orientation]
    theta = [n * mp.pi / 3 + phi for n in range(6)]
    tiny = mp.mpf(10) ** (-(mp.mp.dps - 5))
    vz = [mp.cos(t) if abs(mp.cos(t)) > tiny else mp.mpf(0) for t in theta]
    vx = [mp.sin(t) if abs(mp.sin(t)) > tiny else mp.mpf(0) for t in theta]
    return theta, vz, vx


def mp_fixed_point(orientation, p):
    """The paper's unsheared fixed line (Sec. 3, Sec. 5.1)."""
    p = mp.mpf(p)
    if orientation == "horizontal":
        return [p, p, mp.mpf(1), 1 / p, 1 / p, mp.mpf(1)]
    return [p * p, p, 1 / p, 1 / (p * p), 1 / p, p]


def mp_jacobian(P):
    """dR_n/dP_m of Eq. discretemaster, written out term by term."""
    J = mp.matrix(6, 6)
    for n in range(6):
        J[n, n] += -1 - P[(n + 2) % 6] - P[(n - 2) % 6]
        J[n, (n + 1) % 6] += 1 + P[(n - 1) % 6]
        J[n, (n - 1) % 6] += 1 + P[(n + 1) % 6]
        J[n, (n + 2) % 6] += -P[n]
        J[n, (n - 2) % 6] += -P[n]
    return J


def mp_operator(orientation, p, q):
    """Reduced M(q) and the lift rows of the horizontal directions."""
    _, vz, vx = mp_star(orientation)
    J = mp_jacobian(mp_fixed_point(orientation, p))
    q = mp.mpf(q)
    A = mp.matrix(6, 6)
    for n in range(6):
        for m in range(6):
            A[n, m] = J[n, m] - (1j * q * vx[n] if n == m else 0)
    act = [n for n in range(6) if vz[n] != 0]
    lat = [n for n in range(6) if vz[n] == 0]
    sub = lambda r, c: mp.matrix([[A[i, j] for j in c] for i in r])  # noqa: E731
    Arr = sub(act, act)
    X = None
    if lat:
        X = -(mp.inverse(sub(lat, lat)) * sub(lat, act))
        Arr = Arr + sub(act, lat) * X
    M = mp.matrix(len(act), len(act))
    for i, n in enumerate(act):
        for j in range(len(act)):
            M[i, j] = Arr[i, j] / vz[n]
    return M, act, lat, X, vz


def _sort_key(k):
    return (float(mp.re(k)), float(mp.im(k)))


def mp_spectrum(orientation, p, q):
    """Eigenvalues of M(q) (40 digits), sorted by real then imaginary part."""
    with mp.workdps(DPS):
        M = mp_operator(orientation, p, q)[0]
        E = mp.eig(M, left=False, right=False)
        return sorted((complex(e) for e in E), key=lambda c: (c.real, c.imag))


# ----------------------------------------------------------------------------
# Response: Eq. responseform by composite Gauss-Legendre quadrature
# ----------------------------------------------------------------------------
def response_qmax(z, width, *, p=RESPONSE_P, floor=1e-30):
    """Wavenumber beyond which the integrand is below ``floor`` of its peak.

    The bound used is the load transform times the slowest decay,
    ``exp(-q^2 w^2 / 4 + max_j Re kappa_j(q) z)``, with ``Re kappa`` from a
    coarse double-precision spectrum (the decaying modes decay at least as
    fast as ``-D q^2`` in region A and faster beyond, Fig. hhspectrum).
    """
    qs = np.geomspace(1e-4, max(200.0, 40.0 / width), 4000)
    kap = _np_decaying(p, qs)[0]
    log_bound = -qs ** 2 * width ** 2 / 4 + kap.real.max(axis=1) * z
    ok = np.flatnonzero(log_bound > math.log(floor))
    return float(qs[ok[-1]] * 1.05)


def _panels(z, x_extent, width, p=RESPONSE_P):
    """Panel edges in q: phase change per panel <= ~6 rad (GL-20: ~1e-29)."""
    qmax = response_qmax(z, width, p=p)
    freq = x_extent + 1.2 * _C_HAB * z + 1.0          # |d phase / dq|
    h = 6.0 / freq
    edges = [0.0]
    while edges[-1] < qmax:
        # The integrand varies on the scale ~ max(1, q) apart from the phase.
        edges.append(edges[-1] + min(h, 0.5 + 0.1 * edges[-1]))
    edges = np.asarray(edges)
    return edges * (qmax / edges[-1]) if edges.size > 8 else np.linspace(0, qmax, 9)


def _gl(edges, order):
    t, w = np.polynomial.legendre.leggauss(order)
    a, b = edges[:-1, None], edges[1:, None]
    q = ((b - a) / 2 * t + (a + b) / 2).ravel()
    wq = ((b - a) / 2 * w).ravel()
    return q, wq


def _mp_sigma_hat(q, z_list, width, p=RESPONSE_P):
    """sum_n vz_n^2 Q_n(q, z) for each z (mpmath, 40 digits)."""
    M, act, lat, X, vz = mp_operator("horizontal", p, q)
    E, ER = mp.eig(M)
    dec = [j for j in range(len(E)) if mp.re(E[j]) < 0]
    assert len(dec) == 2, "expected two decaying modes"
    top = [i for i, n in enumerate(act) if vz[n] > 0]
    F = width * mp.sqrt(mp.pi) * mp.exp(-(mp.mpf(q) * width) ** 2 / 4)
    V = mp.matrix([[ER[i, j] for j in dec] for i in top])
    c = mp.lu_solve(V, mp.matrix([F, F]))
    w = [sum(vz[n] ** 2 * ER[i, j] for i, n in enumerate(act)) for j in dec]
    return [sum(c[k] * mp.exp(E[j] * z) * w[k] for k, j in enumerate(dec))
            for z in z_list]


def response_reference_mp(z, x_list, width=RESPONSE_WIDTH, *, p=RESPONSE_P,
                          order=20):
    """sigma_zz(x, z) of the P0 = P1 Gaussian load (mpmath, 40 digits)."""
    edges = _panels(z, max(abs(v) for v in x_list), width, p)
    qn, wn = _gl(edges, order)
    with mp.workdps(DPS):
        z_mp = mp.mpf(z)
        acc = [mp.mpf(0)] * len(x_list)
        for q, w in zip(qn, wn):
            s = _mp_sigma_hat(float(q), [z_mp], width, p)[0]
            for i, x in enumerate(x_list):
                acc[i] += w * mp.re(mp.exp(1j * mp.mpf(q) * x) * s)
        return [float(v / mp.pi) for v in acc]


# ----------------------------------------------------------------------------
# Double-precision counterparts (independent of dfcn as well)
# ----------------------------------------------------------------------------
def _np_operator(p, q):
    """Batched M(q) for the horizontal star at the fixed point (numpy)."""
    th = (np.arange(6) - 0.5) * np.pi / 3
    vz, vx = np.cos(th), np.sin(th)
    vz[[2, 5]] = 0.0
    vx[[2, 5]] = [1.0, -1.0]
    P = np.array([p, p, 1.0, 1 / p, 1 / p, 1.0])
    J = np.zeros((6, 6))
    for n in range(6):
        J[n, n] += -1 - P[(n + 2) % 6] - P[(n - 2) % 6]
        J[n, (n + 1) % 6] += 1 + P[(n - 1) % 6]
        J[n, (n - 1) % 6] += 1 + P[(n + 1) % 6]
        J[n, (n + 2) % 6] -= P[n]
        J[n, (n - 2) % 6] -= P[n]
    A = J[None] - 1j * q[:, None, None] * np.diag(vx)[None]
    act, lat = np.array([0, 1, 3, 4]), np.array([2, 5])
    X = -np.linalg.solve(A[:, lat][:, :, lat], A[:, lat][:, :, act])
    Arr = A[:, act][:, :, act] + A[:, act][:, :, lat] @ X
    return Arr / vz[act][None, :, None], vz[act]


def _np_decaying(p, q):
    """Decaying eigenpairs (Re kappa < 0) of the batched M(q)."""
    M, vza = _np_operator(p, np.asarray(q, dtype=float))
    kap, V = np.linalg.eig(M)
    order = np.argsort(kap.real, axis=1)[:, :2]
    kap = np.take_along_axis(kap, order, axis=1)
    V = np.take_along_axis(V, order[:, None, :], axis=2)
    if np.any(kap.real >= 0):
        raise RuntimeError("fewer than two decaying modes")
    return kap, V, vza


def response_reference_double(z, x, width=RESPONSE_WIDTH, *, p=RESPONSE_P,
                              order=24, refine=2):
    """sigma_zz(x, z) by the fine composite Gauss-Legendre rule in double.

    Same integrand as :func:`response_reference_mp` (horizontal star, load
    ``P0 = P1 = exp(-(x/width)^2)`` about the fixed point ``p``),
    ``refine`` times more panels and a higher order; vectorised over nodes
    and x.
    """
    x = np.asarray(x, dtype=float)
    edges = _panels(z, float(np.abs(x).max()), width, p)
    edges = np.interp(np.arange(refine * (edges.size - 1) + 1) / refine,
                      np.arange(edges.size), edges)
    q, w = _gl(edges, order)
    kap, V, vza = _np_decaying(p, q)
    F = width * np.sqrt(np.pi) * np.exp(-(q * width) ** 2 / 4)
    c = np.linalg.solve(V[:, :2, :], np.stack([F, F], axis=1)[..., None])[..., 0]
    wz = np.einsum("i,qij->qj", vza ** 2, V)
    ws = w * np.sum(c * np.exp(kap * z) * wz, axis=1)     # (nq,)
    out = np.zeros(x.size)
    step = max(1, 4_000_000 // max(1, x.size))             # bounded memory
    for i in range(0, q.size, step):
        out += (np.exp(1j * np.outer(x, q[i:i + step])) @ ws[i:i + step]).real
    return out / np.pi


# ----------------------------------------------------------------------------
def generate(verbose=True):
    """Compute every reference; returns a JSON-serialisable dict."""
    out = {"meta": {"dps": DPS, "mpmath": mp.__version__,
                    "generated_by": "benchmarks/references.py"}}
    t0 = time.perf_counter()
    out["slab"] = {}
    for kind, (a, b) in SLAB_CASES.items():
        for d in SLAB_DEPTHS:
            key = f"{kind}:{d:g}"
            out["slab"][key] = slab_reference(kind, a, b, d, slab_z(d))
            if verbose:
                print(f"slab {key}: G = {out['slab'][key]['G']!r} "
                      f"({time.perf_counter() - t0:.1f} s)")
    out["spectrum"] = {}
    for orient, p in SPECTRUM_CASES.items():
        kap = [mp_spectrum(orient, p, q) for q in SPECTRUM_Q]
        out["spectrum"][orient] = dict(
            p=p, q=list(SPECTRUM_Q),
            re=[[k.real for k in row] for row in kap],
            im=[[k.imag for k in row] for row in kap])
        if verbose:
            print(f"spectrum {orient} ({time.perf_counter() - t0:.1f} s)")
    out["response"] = {}
    for z in RESPONSE_DEPTHS:
        xs = response_x(z)
        idx = response_mp_x(z)
        vals = response_reference_mp(z, [float(xs[i]) for i in idx])
        out["response"][f"{z:g}"] = dict(z=z, p=RESPONSE_P, width=RESPONSE_WIDTH,
                                         x_index=idx,
                                         x=[float(xs[i]) for i in idx],
                                         sigma_zz=vals)
        if verbose:
            print(f"response z={z:g} ({time.perf_counter() - t0:.1f} s)")
    return out


def load(path=JSON_PATH):
    """The stored references (run this module to regenerate them)."""
    with open(path) as fh:
        return json.load(fh)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=JSON_PATH)
    args = ap.parse_args(argv)
    data = generate()
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
