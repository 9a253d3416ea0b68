"""What a teacher needs on the page: introduction, notes, figures, units.

Plain data and small pure functions (no Panel import), read by the views'
registry:

* :data:`INTRODUCTION` - an HTML fragment for students and teachers;
* :func:`illustration_svg` - inline SVG drawings of the star, splitting,
  fusion and annihilation, computed from the star's geometry (``app._svg``);
* :data:`VIEW_NOTES` - two lines of "what to notice" per view;
* :data:`PRESET_NOTES` - per figure preset: what to notice, and where dfcn
  differs from the paper (and whether the paper is wrong or only silent);
  :data:`NEW_PRESETS` proposes presets for the views being added;
* :data:`PRESET_FIGURES` - what each of the paper's figures shows in full
  (panels, depths, contour levels, axis ranges, the Im-kappa scale), for the
  page to draw the whole figure;
* :data:`CSV_COLUMNS`, :func:`csv_label`, :data:`CONTROL_UNITS` - human
  names with units for the CSV export.

Every statement is checked against the paper (Socolar, Schaeffer & Claudin,
EPJ E; equation and figure names are its LaTeX labels) or computed with
dfcn; the paper's figures themselves are not in the text, so what a figure
shows is taken from its caption and the text around it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

from . import _svg

__all__ = ["INTRODUCTION", "ILLUSTRATIONS", "illustration_svg", "VIEW_NOTES",
           "Note", "PRESET_NOTES", "NewPreset", "NEW_PRESETS", "Panel",
           "Figure", "PRESET_FIGURES", "panel_controls", "HVCONTOUR_LEVELS",
           "HHRESPONSE_DEPTHS", "UNITS", "Column", "CSV_COLUMNS",
           "csv_label", "CONTROL_UNITS"]

# -- introduction ------------------------------------------------------------

INTRODUCTION = """\
<p>In a pile of grains, force travels along <b>force chains</b>: lines of
grains carrying a compressive force. In the double-Y model every chain
carries the same force f* along one of the six directions of a <b>star</b>:
the <i>horizontal</i> star at ±30°, ±90° and ±150° from the downward
vertical, the <i>vertical</i> star at 0°, ±60°, ±120° and 180°. A chain is
<i>directed</i>: it starts where the load puts it in (or at a vertex) and
runs until it ends.</p>
<p>Two events change the network, at 120° vertices so that forces balance.
<b>Splitting</b> (⅄): one chain meets a defect and becomes two.
<b>Fusion</b> (Y): two chains 120° apart meet and become one. Direction
matters: in the drawing two chains started at the top cross, but if one is
started at the bottom instead they may fuse. Head-on meetings
(annihilation) are neglected.</p>
<p>Lengths are in units of the splitting length λ = 1, the distance a lone
chain runs on average before it splits. P<sub>n</sub> is the density of
chains in direction n.</p>
<p>Deep in a loaded slab the densities settle on a <b>fixed point</b>, where
splitting and fusion balance. Its parameter p is the density P1 there:
p = 1 is isotropic; large p is strongly anisotropic, downward chains far
outnumbering upward ones. The anisotropy comes from the loading, not the
material. Without fusion (the linear theory) splitting multiplies the
chains without bound: in a slab deeper than about λ the densities come out
negative, so fusion cannot be left out.</p>
"""

# -- illustrations -----------------------------------------------------------

#: The drawings :func:`illustration_svg` makes, with what each shows.
ILLUSTRATIONS = MappingProxyType({
    "star-horizontal": "the horizontal star, theta_n = (n - 1/2) pi/3 "
                       "(Fig. stars(a))",
    "star-vertical": "the vertical star, theta_n = n pi/3 (Fig. stars(b))",
    "splitting": "a chain from the top splits at a defect (Fig. "
                 "forcechains(c))",
    "fusion": "two chains from the top cross; one from the bottom may fuse "
              "(Fig. forcechains(a, b))",
    "annihilation": "the ambiguous middle chain: annihilation or one "
                    "direction (Fig. annihilation)",
})


def illustration_svg(kind):
    """A self-contained inline SVG drawing.

    Parameters
    ----------
    kind : str
        One of :data:`ILLUSTRATIONS`.

    Returns
    -------
    str
        An ``<svg>`` element with a ``viewBox``, no script and no external
        reference, drawn in ``currentColor`` (it follows the page's theme).
        Chains are directed: the arrow shows the direction of propagation.

    Examples
    --------
    >>> illustration_svg("star-vertical").startswith("<svg")
    True
    """
    if kind == "star-horizontal":
        return _svg.star_svg("horizontal")
    if kind == "star-vertical":
        return _svg.star_svg("vertical")
    if kind == "splitting":
        return _svg.splitting_svg()
    if kind == "fusion":
        return _svg.fusion_svg()
    if kind == "annihilation":
        return _svg.annihilation_svg()
    raise ValueError(f"kind must be one of {sorted(ILLUSTRATIONS)}; "
                     f"got {kind!r}")


# -- views -------------------------------------------------------------------

#: Two lines of "what to notice" per view: today's views (``app.state.VIEWS``)
#: and the ones being added (``strong``: the nonlinear response to a strong
#: load; ``footprint``: sigma_zz(x, y) under the 3D icosahedral star;
#: ``nfold``: the appendix's linear theory).
VIEW_NOTES = MappingProxyType({
    "phase": (
        "Every trajectory is a straight line of slope −1 (P1 + P3 = G is "
        "conserved) and none crosses the curve P1 P3 = 1, where every point "
        "is a fixed point.",
        "Make the slab deeper: its path (red) starts closer to the fixed line "
        "(or just below P1 + P3 = 2) and stays near a fixed point longer."),
    "spectrum": (
        "Only the branches with Re κ < 0 decay with depth and build the "
        "response; near q = 0 they follow κ ≈ −D q² ± i c q: two peaks moving "
        "at slope c and spreading diffusively with D.",
        "Move p towards 1: D grows without bound and the quadratic region "
        "near q = 0 shrinks; at large q Re κ levels off on a plateau."),
    "response": (
        "Down to depths of order λ (deeper near p = 1) the response is one "
        "central peak, much like the elastic Flamant curve (dashed); deeper, "
        "two Gaussian peaks emerge and move to x = ±c z (dotted).",
        "Drag z up: the area under σzz (the total force) never changes; in "
        "scaled mode the deep peaks keep their height and place and only "
        "sharpen."),
    "map": (
        "Follow one peak under the load turning into two diverging peaks, "
        "the crossover from elastic-like to hyperbolic response.",
        "Switch the star: for the horizontal star the peaks always travel "
        "along the chain directions at 30° (c = 1/√3); for the vertical star "
        "their angle depends on p."),
    "slab": (
        "σzz is the same at every depth (force balance), while the "
        "densities sit on fixed-point plateaus; for G > 2 these are joined by "
        "a transition region whose width is of order λ.",
        "Watch σxx: it peaks in the transition region; for the horizontal "
        "star, down- and up-going chains meet there and fuse into horizontal "
        "ones."),
    "strong": (
        "For a weak load σ − σ* is the linear response times the amplitude a; "
        "the relative departure from it grows in proportion to a (second "
        "order).",
        "Turn the load up towards the background density and beyond: the "
        "readout shows when the linear theory stops being right."),
    "footprint": (
        "Under the icosahedral star (one chain direction straight down) a "
        "load on the vertical chain gives a footprint with the star's "
        "three-fold symmetry about the vertical, not necessarily circular.",
        "Its total vertical force, the integral of σzz over the plane, is "
        "the same at every depth."),
    "nfold": (
        "Without fusion, splitting multiplies the chains: past the critical "
        "depth d_c the outgoing force densities turn negative, which no real "
        "network can do.",
        "d_c is of order λ (n = 6: d_c ≈ 1.16; n = 5: 0.50; n = 7: 1.78): the "
        "linear theory fails as soon as chains can turn round."),
})


# -- figure presets -----------------------------------------------------------

@dataclass(frozen=True)
class Note:
    """What a preset shows a student, and how dfcn relates to the paper.

    Attributes
    ----------
    notice : str
        One line: what to notice.
    differs : str
        One line: where dfcn differs from the paper's figure and whether the
        paper is wrong there or only silent.
    """

    notice: str
    differs: str


#: One :class:`Note` per key of ``app.state.FIGURE_PRESETS``.
PRESET_NOTES = MappingProxyType({
    "Fig. soln(a): slab, G > 2 (tanh)": Note(
        "Two flat fixed-point plateaus (top: P1 ≈ 3, P3 ≈ 1/3; bottom: "
        "mirrored) joined mid-slab by a layer of width of order λ, where σxx "
        "rises from 3.67 to 4.49.",
        "The paper does not give this figure's data; dfcn uses P1(0) = "
        "P3(d) = 3, d = 10 (type I, G = 3.33) and the exact closed form of "
        "Eq. solns."),
    "Fig. soln(b): slab, G < 2 (tan)": Note(
        "A plateau near the isotropic point P1 = P3 = 1 in the middle and "
        "boundary layers that approach it slowly, like 1/z.",
        "The paper gives only G = 2 − ε; dfcn uses P1(0) = P3(d) = 0.5, "
        "d = 100 (type III, G = 1.998). Mind the different z scale from (a), "
        "as the paper says."),
    "Fig. traj: P1-P3 phase portrait": Note(
        "Lines of slope −1 flow with depth towards or away from the fixed "
        "line P1 P3 = 1; deep slabs must start where the shading is.",
        "The paper shades its regions 'roughly' and does not mark A or B by "
        "coordinates; dfcn draws the exact regions at this depth, which also "
        "admit starts far above the fixed line (P1(0) = 2, P3(d) = 10, "
        "d = 30 starts at P3(0) = 8.1): the caption is incomplete there, not "
        "wrong."),
    "Fig. hhspectrum(a): horizontal, p = 3": Note(
        "A decaying complex pair leaves q = 0 as −D q² ± i c q (region A), "
        "bends (B) and flattens to a plateau (C).",
        "dfcn draws all four branches, growing ones included, as the paper's "
        "'lower thick line' implies it does; the paper gives no numbers for "
        "the A/B/C boundaries and dfcn does not mark them."),
    "Fig. hhspectrum(b): horizontal, p = 1.001, log": Note(
        "On log axes the three regimes are clear: |Re κ| ∝ q² (A), ∝ q (B), "
        "flat (C); near p = 1 the linear regime B is wide.",
        "The paper's q range is not stated; dfcn shows q from 1e-5 to 100. "
        "Only Re κ is shown in the paper; dfcn draws |Im κ| too (hide it "
        "in the legend)."),
    "Fig. hhresponse: horizontal, p = 3, scaled": Note(
        "Scaled by √z against x/z, the deep profiles keep their height and "
        "place and sharpen around x/z = ±1/√3: two diffusive peaks along "
        "the chain directions.",
        "The paper says only 'scaled'; dfcn plots √z σzz against x/z, which "
        "fits its remark on the deep peaks but not its 'top to bottom' order "
        "at x = 0 (0.57, 0.80, 0.83 for z = 0.2, 0.5, 1): the paper may have "
        "offset the curves. Its grid q = (n − ½)·0.01 aliases beyond "
        "z ≈ 540; dfcn keeps 1e-6 to z = 1e4."),
    "Fig. solnv: vertical slab, d = 10": Note(
        "Plateaus, a mid-slab transition with a σxx bump, and boundary "
        "layers at both faces that the horizontal star does not have.",
        "Same data as the caption (P0(0) = 4, P1(0) = P5(0) = 2.5, mirrored "
        "at the bottom, d = 10); dfcn solves the two-point problem "
        "numerically (convergence and error estimate in the readout)."),
    "Fig. hvspectrum(a): vertical, p = 2": Note(
        "Six branches; the slow decaying pair starts as −D q² ± i c q with "
        "c = 0.522: the deep peaks travel 27.6° from the vertical, not along "
        "a chain direction (0°, ±60°).",
        "The paper shows only the decaying branches and multiplies Im κ by "
        "15; dfcn draws all six unscaled, so |Im κ| up to 17.5 squeezes the "
        "broad peak of the top decaying branch near q = 2.5 (Re κ from −0.94 "
        "at q = 2 up to −0.81) into a small bump: zoom in."),
    "Fig. hvspectrum(b): vertical, p = 1.1": Note(
        "Closer to p = 1 the quadratic region near q = 0 is narrower and "
        "D = 3.46 (0.333 at p = 2) is larger: the peaks spread faster.",
        "As in (a): the paper scales Im κ by 15 and shows decaying branches "
        "only; dfcn does neither."),
    "Fig. hvresponse: vertical, P0 load, z = 1": Note(
        "At z = 1 the response has a central peak with long tails, "
        "Lorentzian-like, as in an elastic medium; the two loads differ "
        "until z ≫ λ.",
        "The paper states neither p nor the depths of panels (b)-(d); dfcn "
        "uses p = 2. Its remark that both loads give the same σzz(0) holds "
        "for the injected chains only: the total σzz(x, 0) differs by 2 % "
        "(outgoing chains)."),
    "Fig. hvcontour: vertical, P1 = P5 = 2x, map": Note(
        "One peak under the load becomes two (at p = 2 the centre of σzz "
        "turns into a dip at z = 5.9: set the map depth to 10); near the "
        "surface the injected P1 and P5 chains show as side peaks near "
        "x = ±z tan 60°.",
        "dfcn scales the caption's contour values to the map's colour range "
        "(read at ε = 1 they span the field: its peak is 0.105 at z = 1, "
        "0.026 at z = 4). At p = 2 (p is not stated) the exact σzz is > 0 "
        "for z ≥ 0.1 and the two peaks separate deeper than the caption's "
        "'between z = 0.5 and 4.0'; the paper's q ≤ 10 grid gives ripples "
        "2π/10 apart and σzz down to −0.002 at z = 0.3, so its −0.001 contour "
        "and small surface peaks are likely artefacts."),
})


@dataclass(frozen=True)
class NewPreset:
    """A preset proposed for a view being added.

    Attributes
    ----------
    view : str
        Its view (a key of :data:`VIEW_NOTES`).
    controls : dict
        Control values: existing controls by their ``app.state`` names, new
        ones by the names proposed here (the app's registry decides).
    note : Note
    """

    view: str
    controls: dict
    note: Note


#: Presets proposed for the views being added (name -> :class:`NewPreset`).
NEW_PRESETS = MappingProxyType({
    "Strong load: horizontal, p = 3, load = background": NewPreset(
        "strong",
        {"orientation": "horizontal", "p": 3.0, "z": 1.0,
         "amp0": 1.0, "amp1": 1.0, "width": 0.632455532, "strong_amp": 1.0},
        Note("The Fig. hhresponse load as large as the background density of "
             "the loaded chains (a = P1 = 3): compare σzz with a times the "
             "linear response.",
             "Beyond the paper: it treats weak loads only (Sec. 4); the "
             "nonlinear solve is dfcn's own, checked against the slab closed "
             "forms and the linear limit.")),
    "3D footprint: icosahedral star, p = 2, z = 2": NewPreset(
        "footprint",
        {"icosa_p": 2.0, "z": 2.0, "width": 0.5, "load_group": "s_z = 1"},
        Note("A load on the straight-down chain spreads into a three-fold "
             "footprint; ν1 and ν2 are in the readout.",
             "Beyond the paper: it says the 3D response 'can be calculated "
             "numerically' but does not; its printed ν1 (2/3 at p = 1) "
             "double-counts a chain group: dfcn finds 1.")),
    "n-fold star: n = 6, linear slab": NewPreset(
        "nfold",
        {"nfold_n": 6, "slab_depth": 2.0},
        Note("Densities of the linear theory in a slab deeper than "
             "d_c ≈ 1.16: the outgoing ones dip below zero.",
             "The appendix's Eq. matrixm prints the diagonal as +1/c_j and "
             "E1 with b = a(1 − c1); the computation needs −1/c_j and "
             "b = a(1 + c1) (the paper is wrong there; see docs/nfold.md).")),
})


# -- what each figure shows in full -------------------------------------------

#: Fig. hvcontour's contour values, in the order of its caption.
HVCONTOUR_LEVELS = (-0.001, 0.0, 0.001, 0.005, 0.007, 0.01, 0.014, 0.02,
                    0.028, 0.04, 0.056, 0.08)
#: Fig. hhresponse(b)'s depths, from the top curve to the bottom one.
HHRESPONSE_DEPTHS = (0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


@dataclass(frozen=True)
class Panel:
    """One panel of a figure of the paper, as the page can draw it.

    Attributes
    ----------
    label : str
        ``"(a)"``, ``"(b)"``, ... (``""`` for a one-panel figure).
    shows : str
        What the panel shows, from its caption and text.
    view : str
        The app view that draws it.
    controls : dict
        Control values that differ from the figure's preset.
    curves : tuple of str
        What is drawn: CSV column names of the view (``szz``, ``P2``,
        ``re_dec_0``, ...) or ``"P_n"`` for all six densities.
    depths : tuple of float
        Depths overlaid in one panel (empty: the preset's ``z``).
    loads : tuple of str
        ``app.state.LOAD_PRESETS`` names overlaid (empty: the preset's).
    x_range, y_range : tuple or None
        Axis ranges, where the paper fixes them.
    scale : str
        ``"raw"``, or ``"scaled"`` (sqrt(z) sigma against x/z).
    im_scale : float
        Factor applied to Im kappa (Fig. hvspectrum: 15).
    decaying_only : bool
        Draw only the branches with Re kappa < 0.
    levels : tuple of float
        Absolute contour levels (units of :data:`UNITS`).
    marks : dict
        Labelled points ``{label: (x, y)}`` in the panel's coordinates.
    from_paper : tuple of str
        The fields whose values the paper states; the others are dfcn's
        choices where the paper is silent.
    """

    label: str
    shows: str
    view: str
    controls: dict = field(default_factory=dict)
    curves: tuple = ()
    depths: tuple = ()
    loads: tuple = ()
    x_range: tuple | None = None
    y_range: tuple | None = None
    scale: str = "raw"
    im_scale: float = 1.0
    decaying_only: bool = False
    levels: tuple = ()
    marks: dict = field(default_factory=dict)
    from_paper: tuple = ()


@dataclass(frozen=True)
class Figure:
    """A figure of the paper: its caption's gist and its panels."""

    caption: str
    panels: tuple


_SLAB_CURVES = ("P1", "P2", "P3", "szz", "sxx")
_SPEC = tuple(f"{c}_{j}" for j in range(6) for c in ("re_dec", "im_dec"))

#: What each figure preset's figure shows in full (key: the preset's name).
PRESET_FIGURES = MappingProxyType({
    "Fig. soln(a): slab, G > 2 (tanh)": Figure(
        "Symmetric slab, G > 2: an exponentially localised transition region "
        "in the middle.",
        (Panel("(a)", "P1, P2, P3 against z; plateaus and the mid-slab "
               "transition", "slab", curves=_SLAB_CURVES,
               x_range=(0.0, 10.0)),)),
    "Fig. soln(b): slab, G < 2 (tan)": Figure(
        "Symmetric slab, P1 + P3 = 2 − ε: power-law boundary layers and a "
        "plateau in the middle.",
        (Panel("(b)", "P1, P2, P3 against z (a longer z scale than (a))",
               "slab", curves=_SLAB_CURVES, x_range=(0.0, 100.0)),)),
    "Fig. traj: P1-P3 phase portrait": Figure(
        "(a) Trajectories of Eq. hp13, the fixed line P1 P3 = 1 (thick "
        "dotted), arrows with increasing z, points A and B; (b) shaded "
        "regions where deep slabs must start.",
        (Panel("(a)", "trajectories of slope −1, the fixed line, flow "
               "arrows; A and B as dfcn reads them (the paper gives no "
               "coordinates): A the start of the type I slab of Fig. soln(a), "
               "near the fixed line; B that of the type III slab of Fig. "
               "soln(b), just below P1 + P3 = 2", "phase",
               curves=("fixed_line", "flow", "arrows"),
               x_range=(0.0, 4.0), y_range=(0.0, 4.0),
               marks={"A": (3.0, 0.33335), "B": (0.5, 1.49849)}),
         Panel("(b)", "the regions where U = (P1(0), P3(0)) must lie for "
               "deep slabs, and the tangent line P1 + P3 = 2", "phase",
               curves=("regions", "tangent"), x_range=(0.0, 4.0),
               y_range=(0.0, 4.0)))),
    "Fig. hhspectrum(a): horizontal, p = 3": Figure(
        "Spectrum of the horizontal star at P1 = 3: thick Re κ, thin Im κ; "
        "regions A, B, C.",
        (Panel("(a)", "all branches of κ(q), Re thick, Im thin",
               "spectrum", controls={"p": 3.0},
               curves=tuple(f"{c}_{j}" for j in range(4) for c in (
                   "re_dec", "re_grow", "im_dec", "im_grow")),
               from_paper=("controls",)),)),
    "Fig. hhspectrum(b): horizontal, p = 1.001, log": Figure(
        "The horizontal star at P1 = 1.001, Re κ only, logarithmic axes: "
        "quadratic (A), linear (B), flat (C).",
        (Panel("(b)", "|Re κ| of the decaying branches against q, log-log",
               "spectrum", controls={"p": 1.001, "q_scale": "log"},
               curves=("re_dec_0", "re_dec_1"), decaying_only=True,
               from_paper=("controls", "decaying_only")),)),
    "Fig. hhresponse: horizontal, p = 3, scaled": Figure(
        "Response of the horizontal star at p = 3 to the load P1 = P0 = "
        "exp(−q²/10) in Fourier space.",
        (Panel("(a)", "the six P_n at the top surface: P1 = P0 imposed, the "
               "others response; P4(x) = P3(−x), P5(x) = P2(−x)", "response",
               controls={"z": 0.0}, curves=("P_n",), depths=(0.0,),
               from_paper=("depths",)),
         Panel("(b)", "scaled σzz at six depths, listed top to bottom as "
               "z = 0.2, 0.5, 1, 2, 5, 10 (z = 10 thick); the scaling and any "
               "offsets are not stated", "response", curves=("szz",),
               depths=HHRESPONSE_DEPTHS, scale="scaled",
               from_paper=("depths",)),
         Panel("(c)", "σzz, σxx, σxz at z = 10 for x > 0 only (σxz is odd in "
               "x)", "response", controls={"z": 10.0},
               curves=("szz", "sxx", "sxz"), depths=(10.0,),
               x_range=(0.0, None), from_paper=("depths", "x_range")))),
    "Fig. solnv: vertical slab, d = 10": Figure(
        "Vertical star, P0(0) = 4, P1(0) = P5(0) = 2.5, P3(d) = 4, P2(d) = "
        "P4(d) = 2.5, d = 10: a σxx bump mid-slab and boundary layers.",
        (Panel("", "P0 ... P3 and σxx against z", "slab",
               curves=("P0", "P1", "P2", "P3", "szz", "sxx"),
               x_range=(0.0, 10.0), from_paper=("x_range",)),)),
    "Fig. hvspectrum(a): vertical, p = 2": Figure(
        "Vertical star at P1 = 2: decaying branches only, Im κ × 15.",
        (Panel("(a)", "Re κ (thick) and 15 Im κ (thin) of the decaying "
               "branches", "spectrum", controls={"p": 2.0}, curves=_SPEC,
               im_scale=15.0, decaying_only=True,
               from_paper=("controls", "im_scale", "decaying_only")),)),
    "Fig. hvspectrum(b): vertical, p = 1.1": Figure(
        "Vertical star at P1 = 1.1: decaying branches only, Im κ × 15.",
        (Panel("(b)", "Re κ (thick) and 15 Im κ (thin) of the decaying "
               "branches", "spectrum", controls={"p": 1.1}, curves=_SPEC,
               im_scale=15.0, decaying_only=True,
               from_paper=("controls", "im_scale", "decaying_only")),)),
    "Fig. hvresponse: vertical, P0 load, z = 1": Figure(
        "Vertical star, both loads of Eq. vpertchoices: σzz solid, σxx "
        "dashed; thick: P0 load, thin: P1 = P5 = 2 load; panels at "
        "increasing depth with their own scales.",
        tuple(Panel(label, shows, "response", controls={"z": z},
                    curves=("szz", "sxx"), depths=(z,),
                    loads=("vertical P0 alone", "vertical P1 = P5 = 2x"),
                    from_paper=("loads",) + (("depths",) if z == 0 else ()))
              for label, shows, z in (
                  ("(a)", "z = 0: same σzz of the injected chains, "
                   "different σxx", 0.0),
                  ("(b)", "a small depth: two different, complicated "
                   "responses", 0.2),
                  ("(c)", "an intermediate depth: central peaks with long "
                   "tails", 1.0),
                  ("(d)", "z ≫ λ: two diffusive Gaussians, the two loads "
                   "alike", 10.0)))),
    "Fig. hvcontour: vertical, P1 = P5 = 2x, map": Figure(
        "Contours of σzz for the load (p0, p1, p5) = (0, 2ε, 2ε) "
        "exp(−(x/0.09)²); two peaks emerge from one between z = 0.5 and 4.",
        (Panel("", "σzz(x, z) with contours at the caption's absolute "
               "values (ε = 1); the window is dfcn's (the paper gives none), "
               "deep enough for the split at z = 5.9 (p = 2)", "map",
               controls={"map_depth": 10.0}, curves=("sigma_zz",),
               levels=HVCONTOUR_LEVELS, x_range=(-8.0, 8.0),
               y_range=(0.0, 10.0), from_paper=("levels",)),)),
})


def panel_controls(preset, panel):
    """Every control of one panel's scene: the preset's, then the panel's.

    Parameters
    ----------
    preset : str
        A key of :data:`PRESET_FIGURES` (and of ``app.state.FIGURE_PRESETS``).
    panel : Panel
        One of its panels.

    Returns
    -------
    dict
        ``{control: value}`` for every control of ``app.state.CONTROLS``;
        depths and loads to overlay are in ``panel.depths``, ``panel.loads``.
    """
    from .state import FIGURE_PRESETS    # the presets' controls
    if preset not in FIGURE_PRESETS:
        raise ValueError(f"preset must be one of {list(FIGURE_PRESETS)}; "
                         f"got {preset!r}")
    return {**FIGURE_PRESETS[preset], "view": panel.view, **panel.controls}


# -- units and CSV column names -----------------------------------------------

#: How dfcn's numbers are normalised (for the CSV header and the page).
UNITS = (
    "Units (Sec. 2.2): lengths in units of the splitting length λ = 1; chain "
    "densities P_n are the paper's rescaled densities with the fusion "
    "constant μ = 1, so P_n = 1 in every direction is the isotropic fixed "
    "point; every chain carries the intensity f* = 1. Stresses are "
    "Eq. stresstensor, σ_ab = f* Σ_n v_a v_b P_n, in units of f*/λ. "
    "Response columns are per unit load amplitude ε (linear theory).")


@dataclass(frozen=True)
class Column:
    """A CSV column: its human name and unit."""

    name: str
    unit: str

    @property
    def label(self):
        """``"name (unit)"``, or the name alone when dimensionless."""
        return f"{self.name} ({self.unit})" if self.unit else self.name


_F = "f*/λ"
_EPS = "ε f*/λ"
_BRANCH = {"re_dec": "Re κ, decaying", "re_grow": "Re κ, growing",
           "im_dec": "Im κ, decaying", "im_grow": "Im κ, growing"}


def _spectrum_columns():
    cols = {("spectrum", "q"): Column("wavenumber q", "1/λ")}
    for key, what in _BRANCH.items():
        for j in range(6):
            cols[("spectrum", f"{key}_{j}")] = Column(f"{what}, branch {j}",
                                                      "1/λ")
    cols.update({
        ("spectrum_lowq", "q"): Column("wavenumber q", "1/λ"),
        ("spectrum_lowq", "re"): Column("low-q Re κ = −D q²", "1/λ"),
        ("spectrum_lowq", "im_p"): Column("low-q Im κ = +c q", "1/λ"),
        ("spectrum_lowq", "im_m"): Column("low-q Im κ = −c q", "1/λ"),
    })
    return cols


#: ``(table, column) -> Column`` for every table the CSV export writes
#: (``# table: <name>`` in the file; the map's grid table is ``map``).
CSV_COLUMNS = MappingProxyType({
    ("phase_fixed_line", "x"): Column("P1 on the fixed line P1 P3 = 1", ""),
    ("phase_fixed_line", "y"): Column("P3 on the fixed line P1 P3 = 1", ""),
    ("phase_tangent", "x"): Column("P1 on the line P1 + P3 = 2", ""),
    ("phase_tangent", "y"): Column("P3 on the line P1 + P3 = 2", ""),
    ("phase_arrows", "x0"): Column("flow arrow start P1", ""),
    ("phase_arrows", "y0"): Column("flow arrow start P3", ""),
    ("phase_arrows", "x1"): Column("flow arrow end P1", ""),
    ("phase_arrows", "y1"): Column("flow arrow end P3", ""),
    ("phase_regions", "alpha"): Column("region shading opacity (display)",
                                       ""),
    ("phase_point", "x"): Column("fixed point P1", ""),
    ("phase_point", "y"): Column("fixed point P3", ""),
    ("phase_slab", "x"): Column("slab trajectory P1(z)", ""),
    ("phase_slab", "y"): Column("slab trajectory P3(z)", ""),
    **_spectrum_columns(),
    ("response", "x"): Column("x", "λ"),
    ("response", "szz"): Column("σzz", _EPS),
    ("response", "sxx"): Column("σxx", _EPS),
    ("response", "sxz"): Column("σxz", _EPS),
    ("response", "flamant"): Column("σzz of Flamant (elastic, same force)",
                                    _EPS),
    ("response", "asym"): Column("σzz of the two-Gaussian large-z form",
                                 _EPS),
    ("map_marker", "x"): Column("x", "λ"),
    ("map_marker", "y"): Column("current depth z", "λ"),
    ("map", "z"): Column("depth z", "λ"),
    ("map", "x"): Column("x", "λ"),
    ("map", "sigma_zz"): Column("σzz", _EPS),
    ("slab", "z"): Column("depth z", "λ"),
    **{("slab", f"P{n}"): Column(f"density P{n}", "") for n in range(6)},
    ("slab", "szz"): Column("σzz", _F),
    ("slab", "sxx"): Column("σxx", _F),
    ("slab", "sxz"): Column("σxz", _F),
})

#: Columns whose meaning changes with a display mode: ``(table, column,
#: mode) -> Column`` (``scaled``: response_scale; ``log``: q_scale).
_MODE_COLUMNS = {
    **{("response", c, "scaled"): Column(f"√z · {name}", "ε f*/√λ")
       for c, name in (("szz", "σzz"), ("sxx", "σxx"), ("sxz", "σxz"),
                       ("flamant", "σzz of Flamant"),
                       ("asym", "σzz of the two-Gaussian form"))},
    ("response", "x", "scaled"): Column("x / z", ""),
    **{("spectrum", f"{key}_{j}", "log"): Column(
        f"|{what}|, branch {j}", "1/λ")
       for key, what in _BRANCH.items() for j in range(6)},
    ("spectrum_lowq", "re", "log"): Column("low-q |Re κ| = D q²", "1/λ"),
    ("spectrum_lowq", "im_p", "log"): Column("low-q |Im κ| = c q", "1/λ"),
}


def csv_label(table, column, mode="raw"):
    """Human name with unit of a CSV column.

    Parameters
    ----------
    table, column : str
        The table (``# table: <name>``) and its column.
    mode : {"raw", "scaled", "log"}
        ``"scaled"``: the response in scaled mode (sqrt(z) sigma against
        x/z); ``"log"``: the spectrum on log axes (absolute values).

    Returns
    -------
    str

    Examples
    --------
    >>> csv_label("response", "szz")
    'σzz (ε f*/λ)'
    >>> csv_label("response", "x", "scaled")
    'x / z'
    """
    if mode not in ("raw", "scaled", "log"):
        raise ValueError("mode must be 'raw', 'scaled' or 'log'; "
                         f"got {mode!r}")
    col = _MODE_COLUMNS.get((table, column, mode)) \
        or CSV_COLUMNS.get((table, column))
    if col is None:
        raise ValueError(f"no CSV column {column!r} in table {table!r}")
    return col.label


#: Units of the controls written in the CSV header (``# name = value``).
CONTROL_UNITS = MappingProxyType({
    "view": "", "orientation": "", "phi_deg": "degrees", "p": "",
    "tilt_deg": "degrees", "z": "λ",
    **{f"amp{n}": "ε" for n in range(6)}, "width": "λ",
    "response_scale": "", "map_depth": "λ", "q_max": "1/λ", "q_scale": "",
    **{f"bc{n}": "" for n in range(6)}, "slab_depth": "λ",
})
