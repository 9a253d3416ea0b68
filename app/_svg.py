"""Inline SVG illustrations of the 6-fold star and its vertices (no Panel).

Every drawing is computed from the star's geometry: direction ``n`` has the
angle ``theta_n`` from the downward vertical toward ``+x`` (``(n - 1/2) pi/3``
for the horizontal star, ``n pi/3`` for the vertical one, Fig. stars) and the
unit vector ``(v_x, v_z) = (sin theta_n, cos theta_n)``.  SVG's ``y`` axis
points down, as the depth ``z`` does, so ``(x, y) = (v_x, v_z)``.

Each directed chain is a ``<g class="chain" data-direction="n">`` holding a
``<line>`` from its start to its end and a ``<polygon>`` arrowhead; each
splitting or fusion vertex is a ``<g class="vertex">`` whose ``data-in`` and
``data-out`` name the directions that meet there (the tests check force
balance with them).  Colours are ``currentColor`` (the page's text colour,
so the drawing follows a light or dark theme) and one accent that reads on
both.
"""

from __future__ import annotations

import math
from html import escape

__all__ = ["ACCENT", "direction", "star_svg", "splitting_svg", "fusion_svg",
           "annihilation_svg"]

#: The accent (vertices, defects): contrast >= 3:1 on white and on #181818.
ACCENT = "#e8590c"
_STROKE = 4.0
_FONT = 15


def direction(orientation, n):
    """``(v_x, v_z)`` of direction ``n`` of the named star (Fig. stars)."""
    if orientation == "horizontal":
        theta = (n - 0.5) * math.pi / 3
    elif orientation == "vertical":
        theta = n * math.pi / 3
    else:
        raise ValueError("orientation must be 'horizontal' or 'vertical'; "
                         f"got {orientation!r}")
    vx, vz = math.sin(theta), math.cos(theta)
    # Exact zeros for the horizontal and vertical directions.
    return (0.0 if abs(vx) < 1e-12 else vx, 0.0 if abs(vz) < 1e-12 else vz)


def _f(v):
    return f"{v:.3f}".rstrip("0").rstrip(".") if v != 0 else "0"


def _arrowhead(x, y, ux, uy, size=11.0):
    """Triangle with its tip at (x, y) pointing along the unit (ux, uy)."""
    bx, by = x - size * ux, y - size * uy
    px, py = -uy * size * 0.5, ux * size * 0.5
    pts = [(x, y), (bx + px, by + py), (bx - px, by - py)]
    return ('<polygon points="' + " ".join(f"{_f(a)},{_f(b)}" for a, b in pts)
            + '" fill="currentColor"/>')


def _chain(orientation, n, x0, y0, length, *, head=0.6, dashed=False):
    """A directed chain of direction ``n`` from (x0, y0), arrow at ``head``."""
    vx, vz = direction(orientation, n)
    x1, y1 = x0 + length * vx, y0 + length * vz
    hx, hy = x0 + head * length * vx, y0 + head * length * vz
    dash = ' stroke-dasharray="7 5"' if dashed else ""
    return (f'<g class="chain" data-direction="{n}">'
            f'<line x1="{_f(x0)}" y1="{_f(y0)}" x2="{_f(x1)}" y2="{_f(y1)}" '
            f'stroke="currentColor" stroke-width="{_STROKE}" '
            f'stroke-linecap="round"{dash}/>'
            + _arrowhead(hx, hy, vx, vz) + "</g>")


def _segment(x0, y0, x1, y1):
    """An undirected chain (no arrow)."""
    return (f'<line class="segment" x1="{_f(x0)}" y1="{_f(y0)}" '
            f'x2="{_f(x1)}" y2="{_f(y1)}" stroke="currentColor" '
            f'stroke-width="{_STROKE}" stroke-linecap="round"/>')


def _vertex(x, y, into, out, label=""):
    ins = " ".join(map(str, into))
    outs = " ".join(map(str, out))
    return (f'<g class="vertex" data-in="{ins}" data-out="{outs}">'
            f'<circle cx="{_f(x)}" cy="{_f(y)}" r="7" fill="{ACCENT}"/>'
            + (_text(x + 12, y - 10, label, anchor="start") if label else "")
            + "</g>")


def _text(x, y, s, *, anchor="middle", size=_FONT, weight="normal"):
    return (f'<text x="{_f(x)}" y="{_f(y)}" text-anchor="{anchor}" '
            f'font-size="{size}" font-weight="{weight}" '
            f'font-family="sans-serif" fill="currentColor">{escape(s)}</text>')


def _grains(orientation, x0, y0, x1, y1, a=24.0, origin=(0.0, 0.0)):
    """Faint hexagonal array of grains whose lattice lines are the star's."""
    out = []
    ox, oy = origin
    h = a * math.sqrt(3) / 2
    rng = range(-20, 21)
    for i in rng:
        for j in rng:
            if orientation == "horizontal":    # rows horizontal
                x, y = ox + (i + 0.5 * (j % 2)) * a, oy + j * h
            else:                              # columns vertical
                x, y = ox + j * h, oy + (i + 0.5 * (j % 2)) * a
            if x0 + 6 <= x <= x1 - 6 and y0 + 6 <= y <= y1 - 6:
                out.append(f'<circle cx="{_f(x)}" cy="{_f(y)}" '
                           f'r="{_f(0.46 * a)}" fill="none" '
                           'stroke="currentColor" stroke-opacity="0.28" '
                           'stroke-width="1.2"/>')
    return "".join(out)


def _surface(x0, x1, y, label=""):
    """A boundary of the sample; its label (if any) goes below the line."""
    return (f'<line x1="{_f(x0)}" y1="{_f(y)}" x2="{_f(x1)}" y2="{_f(y)}" '
            'stroke="currentColor" stroke-width="2" stroke-opacity="0.7"/>'
            + (_text(x1 - 2, y + 16, label, anchor="end", size=12)
               if label else ""))


def _svg(width, height, title, body):
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} '
            f'{height}" width="{width}" height="{height}" role="img" '
            f'aria-label="{escape(title)}" style="max-width:100%;height:auto;'
            f'color:inherit"><title>{escape(title)}</title>{body}</svg>')


def star_svg(orientation):
    """The six directions of the horizontal or vertical star (Fig. stars)."""
    w, h, cx, cy, r0, r1 = 280, 300, 140.0, 158.0, 14.0, 100.0
    body = [f'<line x1="{cx}" y1="{_f(cy - 118)}" x2="{cx}" '
            f'y2="{_f(cy + 118)}" stroke="currentColor" stroke-opacity="0.35" '
            'stroke-width="1.2" stroke-dasharray="4 4"/>',
            _text(8, 16, "x →  ·  z ↓ (depth)", anchor="start", size=12)]
    for n in range(6):
        vx, vz = direction(orientation, n)
        body.append(_chain(orientation, n, cx + r0 * vx, cy + r0 * vz,
                           r1 - r0, head=1.0))
        body.append(_text(cx + (r1 + 20) * vx, cy + (r1 + 20) * vz + 5,
                          f"P{n}", weight="bold"))
    body.append(f'<circle cx="{cx}" cy="{cy}" r="5" fill="{ACCENT}"/>')
    angle = "(n − ½)·60°" if orientation == "horizontal" else "n·60°"
    body.append(_text(cx, h - 5, f"θn = {angle} from the downward vertical",
                      size=12))
    title = (f"The {orientation} 6-fold star: the six chain directions "
             "P0 to P5")
    return _svg(w, h, title, "".join(body))


def splitting_svg():
    """A chain from the top splits at a defect (Fig. forcechains(c))."""
    w, h = 300, 270
    a = 26.0
    cx, cy = 150.0, 118.0
    body = [_grains("vertical", 0, 24, w, h - 10, a=a, origin=(cx, cy)),
            _surface(10, w - 10, 24)]
    body.append(f'<circle cx="{_f(cx)}" cy="{_f(cy)}" r="{_f(0.46 * a)}" '
                f'fill="none" stroke="{ACCENT}" stroke-width="2.5" '
                'stroke-dasharray="4 3"/>')
    body.append(_chain("vertical", 0, cx, 24, cy - 24, head=0.55))
    for n in (1, 5):
        body.append(_chain("vertical", n, cx, cy, 4 * a, head=0.6))
    body.append(_vertex(cx, cy, (0,), (1, 5), label="defect: ⅄ splitting"))
    body.append(_text(w / 2, 16, "a chain injected at the top surface",
                      size=12))
    body.append(_text(w / 2, h - 4,
                      "P0 → P1 + P5: each keeps the intensity f*", size=12))
    return _svg(w, h, "Splitting: a chain injected at the top splits into two "
                "at a defect, at 120 degrees", "".join(body))


def _panel_fusion(ox, fuse):
    """One panel of Fig. forcechains(a, b), horizontal star, offset ox."""
    a = 26.0
    cx, cy = ox + 120.0, 118.0
    top, bottom = 28.0, 226.0
    L = (cy - top) / math.cos(math.pi / 6)
    body = [_grains("horizontal", ox, top, ox + 240, bottom, a=a,
                    origin=(cx, cy)),
            _surface(ox + 6, ox + 234, top),
            _surface(ox + 6, ox + 234, bottom, "bottom")]
    vx, vz = direction("horizontal", 1)
    # In (b) P1 ends in the fusion; in (a) it goes on through the grain.
    body.append(_chain("horizontal", 1, cx - L * vx, cy - L * vz,
                       L if fuse else 2 * L, head=0.55 if fuse else 0.3))
    if not fuse:
        vx0, vz0 = direction("horizontal", 0)
        body.append(_chain("horizontal", 0, cx - L * vx0, cy - L * vz0, 2 * L,
                           head=0.3))
        body.append(_text(ox + 120, 16, "(a) both from the top: they cross",
                          size=13))
    else:
        vx3, vz3 = direction("horizontal", 3)
        Lb = (bottom - cy) / math.cos(math.pi / 6)
        body.append(_chain("horizontal", 3, cx - Lb * vx3, cy - Lb * vz3, Lb,
                           head=0.55))
        body.append(_chain("horizontal", 2, cx, cy, 110.0, head=0.6))
        body.append(_vertex(cx, cy, (1, 3), (2,)))
        body.append(_text(ox + 120, 16, "(b) one from the bottom: Y fusion",
                          size=13))
    return "".join(body)


def fusion_svg():
    """Crossing against fusion (Fig. forcechains(a) and (b))."""
    note = _text(245, 252, "P1 + P3 → P2: the new horizontal chain begins at "
                 "the fusion", size=12)
    return _svg(490, 260, "Fusion: two chains from the top cross; when one "
                "starts at the bottom they may fuse into one",
                _panel_fusion(0.0, False) + _panel_fusion(250.0, True) + note)


def annihilation_svg():
    """The ambiguous middle chain of Fig. annihilation (a, b, c)."""
    panels = []
    L = 58.0
    for k, label in enumerate(("(a) which way?", "(b) annihilation",
                               "(c) one direction")):
        ox = 8.0 + 238.0 * k
        y, xl, xr = 120.0, ox + 62.0, ox + 168.0
        body = [_surface(ox, ox + 228, 40),
                _surface(ox, ox + 228, 200, "bottom"),
                _text(ox + 114, 22, label, size=13)]
        up_l, dn_l = direction("horizontal", 4), direction("horizontal", 0)
        up_r, dn_r = direction("horizontal", 3), direction("horizontal", 1)
        if k == 0:
            body.append(_segment(xl, y, xr, y))
            for (vx, vz), x in ((up_l, xl), (dn_l, xl), (up_r, xr),
                                (dn_r, xr)):
                body.append(_segment(x, y, x + L * vx, y + L * vz))
        elif k == 1:
            # Needles at two top sites: both vertices split (P1 and P0).
            body.append(_chain("horizontal", 1, xl + L * up_l[0],
                               y + L * up_l[1], L, head=0.6))
            body.append(_chain("horizontal", 0, xl, y, L, head=0.6))
            body.append(_chain("horizontal", 2, xl, y, (xr - xl) / 2 - 6,
                               head=0.8))
            body.append(_chain("horizontal", 0, xr + L * up_r[0],
                               y + L * up_r[1], L, head=0.6))
            body.append(_chain("horizontal", 1, xr, y, L, head=0.6))
            body.append(_chain("horizontal", 5, xr, y, (xr - xl) / 2 - 6,
                               head=0.8))
            body.append(_vertex(xl, y, (1,), (0, 2)))
            body.append(_vertex(xr, y, (0,), (5, 1)))
            xm = (xl + xr) / 2
            body.append(f'<path d="M{_f(xm - 7)},{_f(y - 7)}L{_f(xm + 7)},'
                        f'{_f(y + 7)}M{_f(xm - 7)},{_f(y + 7)}L{_f(xm + 7)},'
                        f'{_f(y - 7)}" stroke="{ACCENT}" stroke-width="3"/>')
        else:
            # A needle at the top (left) and one at the bottom (right).
            body.append(_chain("horizontal", 1, xl + L * up_l[0],
                               y + L * up_l[1], L, head=0.6))
            body.append(_chain("horizontal", 0, xl, y, L, head=0.6))
            body.append(_chain("horizontal", 2, xl, y, xr - xl, head=0.55))
            body.append(_chain("horizontal", 4, xr + L * dn_r[0],
                               y + L * dn_r[1], L, head=0.6))
            body.append(_chain("horizontal", 3, xr, y, L, head=0.6))
            body.append(_vertex(xl, y, (1,), (0, 2)))
            body.append(_vertex(xr, y, (2, 4), (3,)))
        panels.append("".join(body))
    note = _text(357, 236, "neglected in the model: head-on chains are rare "
                 "when chains are narrow", size=12)
    return _svg(722, 246, "Annihilation: the middle chain of (a) is two "
                "opposite chains in (b), one directed chain in (c)",
                "".join(panels) + note)
