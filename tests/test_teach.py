"""The explorer's teaching content (app.teach): complete, drawn from the
geometry, faithful to the paper's captions, and naming every CSV column."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import dfcn
from app import teach
from app.scene import Scene
from app import state
from app.state import CONTROLS, FIGURE_PRESETS, LOAD_PRESETS, Explorer

#: The views of today's page (``VIEW_NAMES`` once the views' registry lands).
VIEWS = tuple(getattr(state, "VIEW_NAMES", None) or state.VIEWS)

PAPER = Path("/work/shared/paper/000_b6336736ae994aaf.txt")
NEW_VIEWS = ("strong", "footprint", "nfold")
SVG = "{http://www.w3.org/2000/svg}"


# -- notes --------------------------------------------------------------------

def test_every_view_has_two_lines_of_notes():
    assert set(VIEWS) | set(NEW_VIEWS) == set(teach.VIEW_NOTES)
    for name, lines in teach.VIEW_NOTES.items():
        assert len(lines) == 2 and all(len(s) > 40 for s in lines), name


def test_every_preset_has_notes_and_a_figure():
    assert set(teach.PRESET_NOTES) == set(FIGURE_PRESETS)
    assert set(teach.PRESET_FIGURES) == set(FIGURE_PRESETS)
    for name, note in teach.PRESET_NOTES.items():
        assert len(note.notice) > 40 and len(note.differs) > 40, name
    for name, new in teach.NEW_PRESETS.items():
        assert new.view in NEW_VIEWS and new.controls, name
        assert len(new.note.notice) > 40 and len(new.note.differs) > 40


def test_figure_panels_use_the_apps_controls_and_loads():
    for name, fig in teach.PRESET_FIGURES.items():
        assert fig.panels and fig.caption, name
        for panel in fig.panels:
            assert panel.view in VIEWS, (name, panel.label)
            assert set(panel.controls) <= set(CONTROLS), (name, panel.label)
            assert set(panel.loads) <= set(LOAD_PRESETS), (name, panel.label)
            assert panel.scale in ("raw", "scaled")
            fields = {f for f in teach.Panel.__dataclass_fields__}
            assert set(panel.from_paper) <= fields, (name, panel.label)
            # A value the paper states is set (not the default).
            blank = teach.Panel("", "", panel.view)
            for f in panel.from_paper:
                assert getattr(panel, f) != getattr(blank, f), (name, f)


def test_introduction_is_short_html_with_the_key_ideas():
    text = re.sub(r"<[^>]+>", " ", teach.INTRODUCTION)
    assert len(text.split()) <= 255
    ET.fromstring(f"<div>{teach.INTRODUCTION}</div>")     # well formed
    for word in ("force chains", "Splitting", "Fusion", "λ = 1",
                 "fixed point", "isotropic", "anisotropic", "linear theory",
                 "annihilation"):
        assert word in text, word


# -- the paper's captions -----------------------------------------------------

@pytest.fixture(scope="module")
def paper():
    if not PAPER.exists():
        pytest.skip("the paper's LaTeX is not on this machine")
    return " ".join(PAPER.read_text().split())


def test_contour_levels_are_the_captions(paper):
    m = re.search(r"contour lines are at the set of values \(([^)]*)\)", paper)
    levels = tuple(float(v) for v in m.group(1).split(","))
    assert teach.HVCONTOUR_LEVELS == levels
    (panel,) = teach.PRESET_FIGURES[
        "Fig. hvcontour: vertical, P1 = P5 = 2x, map"].panels
    assert panel.levels == levels and "levels" in panel.from_paper


def test_hhresponse_depths_are_the_captions(paper):
    m = re.search(r"curves correspond to \$z=([0-9.,]+)\$, and \$(\d+)\$",
                  paper)
    depths = tuple(float(v) for v in m.group(1).split(",") if v) + (
        float(m.group(2)),)
    assert teach.HHRESPONSE_DEPTHS == depths
    panels = teach.PRESET_FIGURES[
        "Fig. hhresponse: horizontal, p = 3, scaled"].panels
    assert panels[1].depths == depths and panels[1].scale == "scaled"


def test_hvspectrum_im_scale_and_ps_are_the_captions(paper):
    assert "multiplied by 15" in paper
    for key, p in (("Fig. hvspectrum(a): vertical, p = 2", 2.0),
                   ("Fig. hvspectrum(b): vertical, p = 1.1", 1.1)):
        (panel,) = teach.PRESET_FIGURES[key].panels
        assert panel.im_scale == 15.0 and panel.decaying_only
        assert panel.controls["p"] == p == FIGURE_PRESETS[key]["p"]
        assert f"The case $P_1={p:g}$" in paper


# -- illustrations ------------------------------------------------------------

@pytest.mark.parametrize("kind", sorted(teach.ILLUSTRATIONS))
def test_svg_is_self_contained(kind):
    text = teach.illustration_svg(kind)
    root = ET.fromstring(text)
    assert root.tag == SVG + "svg"
    vb = [float(v) for v in root.get("viewBox").split()]
    assert len(vb) == 4 and vb[2] > 0 and vb[3] > 0
    assert root.find(SVG + "title").text
    for el in root.iter():
        assert el.tag.split("}")[-1] not in ("script", "foreignObject",
                                            "image", "use", "a")
        for attr, value in el.attrib.items():
            assert "href" not in attr and not attr.startswith("on"), attr
            assert "url(" not in value and "http" not in value.replace(
                "http://www.w3.org/2000/svg", "")
    assert "<script" not in text.lower()


def test_svg_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind must be one of"):
        teach.illustration_svg("rotated")


def _chains(root):
    out = []
    for g in root.iter(SVG + "g"):
        if g.get("class") == "chain":
            ln = g.find(SVG + "line")
            d = np.array([float(ln.get("x2")) - float(ln.get("x1")),
                          float(ln.get("y2")) - float(ln.get("y1"))])
            out.append((int(g.get("data-direction")), d / np.hypot(*d)))
    return out


@pytest.mark.parametrize("kind, orientation", [
    ("star-horizontal", "horizontal"), ("star-vertical", "vertical"),
    ("splitting", "vertical"), ("fusion", "horizontal"),
    ("annihilation", "horizontal")])
def test_arrows_follow_dfcns_star(kind, orientation):
    star = dfcn.Star(orientation)
    chains = _chains(ET.fromstring(teach.illustration_svg(kind)))
    assert chains
    if kind.startswith("star"):
        assert sorted(n for n, _ in chains) == list(range(6))
    for n, d in chains:
        # SVG y points down, as z does: (x, y) = (v_x, v_z).
        np.testing.assert_allclose(d, [star.vx[n], star.vz[n]], atol=2e-3)


@pytest.mark.parametrize("kind, orientation, count", [
    ("splitting", "vertical", 1), ("fusion", "horizontal", 1),
    ("annihilation", "horizontal", 4)])
def test_vertices_balance_forces(kind, orientation, count):
    star = dfcn.Star(orientation)
    v = np.stack([star.vx, star.vz], axis=1)
    root = ET.fromstring(teach.illustration_svg(kind))
    vertices = [g for g in root.iter(SVG + "g") if g.get("class") == "vertex"]
    assert len(vertices) == count
    for g in vertices:
        into = [int(n) for n in g.get("data-in").split()]
        out = [int(n) for n in g.get("data-out").split()]
        assert len(into) + len(out) == 3
        # Every chain at a 120-degree vertex carries the same f*.
        np.testing.assert_allclose(v[into].sum(0), v[out].sum(0), atol=1e-12)
        angles = [math.degrees(math.atan2(*(-v[n] if n in into else v[n])))
                  for n in into + out]
        # The three segments leaving the vertex are 120 degrees apart.
        a = sorted(x % 360 for x in angles)
        gaps = np.diff(a + [a[0] + 360])
        np.testing.assert_allclose(gaps, 120.0, atol=1e-9)


# -- CSV names ----------------------------------------------------------------

def _tables(csv):
    tables, name = {}, None
    for line in csv.splitlines():
        if line.startswith("# table: "):
            name = line[len("# table: "):].split(" ")[0]
            tables[name] = None
        elif name is not None and tables[name] is None:
            tables[name] = line.split(",")
    return tables


@pytest.mark.parametrize("view, changes, mode", [
    ("phase", {}, "raw"), ("spectrum", {}, "raw"),
    ("spectrum", {"q_scale": "log"}, "log"), ("response", {}, "raw"),
    ("response", {"response_scale": "scaled", "z": 2.0}, "scaled"),
    ("map", {"map_depth": 2.0}, "raw"), ("slab", {}, "raw")])
def test_every_csv_column_has_a_name_and_unit(view, changes, mode):
    state = Explorer(view=view, **changes)
    scene = Scene(state)
    scene.refresh()
    tables = _tables(scene.csv())
    assert tables, view
    for table, cols in tables.items():
        for col in cols:
            label = teach.csv_label(table, col, mode)
            assert label and label != col, (table, col)


def test_csv_labels_state_units_and_modes():
    assert teach.csv_label("slab", "szz") == "σzz (f*/λ)"
    assert teach.csv_label("response", "szz", "scaled") == "√z · σzz (ε f*/√λ)"
    assert teach.csv_label("spectrum", "re_dec_0", "log").startswith("|Re κ")
    assert teach.csv_label("map", "z") == "depth z (λ)"
    with pytest.raises(ValueError, match="no CSV column"):
        teach.csv_label("slab", "nope")
    with pytest.raises(ValueError, match="mode must be"):
        teach.csv_label("slab", "z", "scaled-ish")
    assert "λ = 1" in teach.UNITS and "μ = 1" in teach.UNITS
    assert set(teach.CONTROL_UNITS) == set(CONTROLS)


def test_doctests():
    import doctest
    res = doctest.testmod(teach)
    assert res.attempted > 0 and res.failed == 0


# -- the numbers quoted in the notes are dfcn's -------------------------------

def _all_text():
    notes = [s for pair in teach.VIEW_NOTES.values() for s in pair]
    notes += [n.notice + " " + n.differs for n in teach.PRESET_NOTES.values()]
    notes += [p.note.notice + " " + p.note.differs
              for p in teach.NEW_PRESETS.values()]
    return " ".join(notes)


def test_quoted_numbers_match_dfcn():
    from dfcn.nfold import nfold_critical_depth
    from dfcn.spectrum import low_q
    text = _all_text()
    assert f"c = {low_q('vertical', 2.0).c:.3f}" in text              # 0.522
    assert f"D = {low_q('vertical', 1.1).D:.2f}" in text              # 3.46
    assert f"({low_q('vertical', 2.0).D:.3f} at p = 2)" in text
    for n, quoted in ((6, "1.16"), (5, "0.50"), (7, "1.78")):
        assert f"{nfold_critical_depth(n):.2f}" == quoted and quoted in text
    star = dfcn.Star("horizontal")
    a = dfcn.slab(star, top=3.0, bottom=3.0, depth=10.0)
    b = dfcn.slab(star, top=0.5, bottom=0.5, depth=100.0)
    far = dfcn.slab(star, top=2.0, bottom=10.0, depth=30.0)
    assert (a.kind, f"{a.G:.2f}") == ("I", "3.33") and "G = 3.33" in text
    assert (b.kind, f"{b.G:.3f}") == ("III", "1.998") and "G = 1.998" in text
    assert f"P3(0) = {np.asarray(far.P)[3, 0]:.1f}" in text          # 8.1


def test_hvcontour_surface_ripples_are_the_q_cutoffs():
    """Fig. hvcontour's note: exact sigma_zz >= 0 near the surface at p = 2,
    the paper's fixed grid (q <= 10) rings below zero, 2 pi/10 apart."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from baselines import response_paper_recipe
    from dfcn.response import GaussianLoad, response
    star, amps = dfcn.Star("vertical"), {1: 2.0, 5: 2.0}
    x = np.linspace(-6.0, 6.0, 1201)
    exact = np.asarray(response(star, 2.0, GaussianLoad(amps, 0.09), x=x,
                                z=[0.1, 0.3, 0.5], rtol=1e-8).sigma_zz)
    assert exact.min() > 0
    recipe = np.asarray(response_paper_recipe(star, 2.0, amps, 0.09, x,
                                              0.3).sigma_zz).reshape(-1)
    assert recipe.min() < -0.002
    # Its small peaks beyond the side peaks are 2 pi / q_max apart.
    far = x > 1.0
    peaks = x[far][1:-1][(recipe[far][1:-1] > recipe[far][:-2])
                         & (recipe[far][1:-1] > recipe[far][2:])]
    np.testing.assert_allclose(np.median(np.diff(peaks)), 2 * np.pi / 10,
                               rtol=0.08)


def test_spectrum_and_slab_claims():
    from dfcn.spectrum import spectrum
    text = _all_text()
    q = np.linspace(0.0, 10.0, 2001)
    kappa = np.asarray(spectrum("vertical", 2.0, q))
    assert f"up to {np.abs(kappa.imag).max():.1f}" in text              # 17.5
    top = np.max(np.where(kappa.real <= 0, kappa.real, -np.inf), axis=1)
    at = {v: top[np.argmin(abs(q - v))] for v in (2.0, 2.5)}
    assert f"−{-at[2.0]:.2f} at q = 2 up to −{-at[2.5]:.2f}" in text
    # The broad peak of the top decaying branch lies near q = 2.5.
    inner = (q > 2.0) & (q < 4.0)
    assert 2.2 < q[inner][np.argmax(top[inner])] < 2.8
    angle = np.degrees(np.arctan(dfcn.low_q("vertical", 2.0).c))
    assert f"{angle:.1f}° from the vertical" in text
    prof = dfcn.slab(dfcn.Star("horizontal"), top=3.0, bottom=3.0,
                     depth=10.0)
    sxx = np.asarray(prof.sigma_xx)
    assert f"rises from {sxx[0]:.2f} to {sxx.max():.2f}" in text
    assert np.asarray(prof.z)[np.argmax(sxx)] == pytest.approx(5.0)


def test_hhresponse_scaled_order_claim():
    from dfcn.response import GaussianLoad, response
    z = np.array([0.2, 0.5, 1.0])
    r = response(dfcn.Star("horizontal"), 3.0, GaussianLoad.hhresponse(),
                 x=[0.0], z=z, rtol=1e-8)
    scaled = np.sqrt(z) * np.asarray(r.sigma_zz).reshape(-1)
    quoted = "(" + ", ".join(f"{v:.2f}" for v in scaled) + " for z = 0.2"
    assert quoted in _all_text()
    assert not np.all(np.diff(scaled) < 0)     # not top-to-bottom in z


def test_hvcontour_levels_span_the_field_at_unit_epsilon():
    from dfcn.response import GaussianLoad, response
    x = np.linspace(-8.0, 8.0, 801)
    r = response(dfcn.Star("vertical"), 2.0,
                 GaussianLoad({1: 2.0, 5: 2.0}, 0.09), x=x, z=[1.0, 4.0],
                 rtol=1e-8)
    peaks = np.asarray(r.sigma_zz).max(axis=1)
    assert (f"its peak is {peaks[0]:.3f} at z = 1, {peaks[1]:.3f} at z = 4"
            in _all_text())
    levels = np.array(teach.HVCONTOUR_LEVELS)
    assert levels[1] < peaks[1] < peaks[0] and levels[-2] < peaks[0]


def test_accent_reads_on_light_and_dark_backgrounds():
    from app._svg import ACCENT

    def luminance(hex_colour):
        rgb = [int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5)]
        lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
               for c in rgb]
        return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]

    for bg in ("#ffffff", "#181818"):
        hi, lo = sorted((luminance(ACCENT), luminance(bg)), reverse=True)
        assert (hi + 0.05) / (lo + 0.05) >= 3.0, bg     # WCAG, graphics


def test_traj_marks_are_the_starts_of_the_slab_presets():
    (a, _) = teach.PRESET_FIGURES["Fig. traj: P1-P3 phase portrait"].panels
    star = dfcn.Star("horizontal")
    for mark, key, kind in (("A", "Fig. soln(a): slab, G > 2 (tanh)", "I"),
                            ("B", "Fig. soln(b): slab, G < 2 (tan)", "III")):
        pre = FIGURE_PRESETS[key]
        prof = dfcn.slab(star, top=pre["bc1"], bottom=pre["bc3"],
                         depth=pre["slab_depth"])
        P = np.asarray(prof.P)
        assert prof.kind == kind
        np.testing.assert_allclose(a.marks[mark], (P[1, 0], P[3, 0]),
                                   atol=1e-5)
    p1, p3 = a.marks["A"]
    assert abs(p1 * p3 - 1) < 1e-4           # A: near the fixed line
    p1, p3 = a.marks["B"]
    assert -0.01 < p1 + p3 - 2 < 0           # B: just below P1 + P3 = 2


def test_every_panel_is_a_valid_scene():
    for name, fig in teach.PRESET_FIGURES.items():
        for panel in fig.panels:
            controls = teach.panel_controls(name, panel)
            assert set(controls) == set(CONTROLS)
            s = Explorer(**controls)
            assert s.view == panel.view
            for z in panel.depths:
                Explorer(**{**controls, "z": z})
    with pytest.raises(ValueError, match="preset must be one of"):
        teach.panel_controls("Fig. 99", teach.PRESET_FIGURES[
            "Fig. solnv: vertical slab, d = 10"].panels[0])


def test_footprint_note_nu1_at_the_isotropic_point():
    from dfcn.icosa import icosa_poisson_ratios
    assert icosa_poisson_ratios(1.0 + 1e-9).nu1 == pytest.approx(1.0)
    assert "(2/3 at p = 1)" in _all_text() and "dfcn finds 1" in _all_text()


def test_hvcontour_split_depth():
    """The note: at p = 2 the centre of sigma_zz becomes a dip at z = 5.9."""
    from scipy.optimize import brentq

    from dfcn.response import GaussianLoad, response
    star, load = dfcn.Star("vertical"), GaussianLoad({1: 2.0, 5: 2.0}, 0.09)

    def curvature(z, h=1e-2):
        s = np.asarray(response(star, 2.0, load, x=[-h, 0.0, h], z=[z],
                                rtol=1e-10).sigma_zz).reshape(-1)
        return (s[0] - 2 * s[1] + s[2]) / h ** 2

    z_split = brentq(curvature, 4.0, 8.0, xtol=1e-3)
    assert f"a dip at z = {z_split:.1f}" in _all_text()
    assert z_split > 4.0                    # deeper than the caption's range
    (panel,) = teach.PRESET_FIGURES[
        "Fig. hvcontour: vertical, P1 = P5 = 2x, map"].panels
    assert panel.controls["map_depth"] > z_split
