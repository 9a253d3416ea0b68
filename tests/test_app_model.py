"""Headless tests of the explorer's state and scene (no server, no browser).

* presets: every figure preset sets every control; load presets set the
  amplitudes and width; labels follow the controls;
* URL state: the values survive a round trip through the query string;
  every URL value is checked against its control before anything
  computes (valid ones kept, each invalid one reported);
* errors: input the model rejects becomes a message, the scene goes on;
* work: which parts recompute on which parameter (counted), hidden views
  compute nothing until shown, a new depth reuses the cached solver;
* the CSV export holds the data on screen and the scene in its header.
"""

import csv
import io
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from app import scene as scene_mod
from app import url
from app.scene import PARTS, VIEWS, Scene
from app.state import (CONTROLS, CUSTOM, DEFAULTS, FIGURE_PRESETS,
                       LOAD_PRESETS, RANGES, VIEW_NAMES, Explorer)

# A value different from the default for each control (same type).
OTHER = {
    "view": "spectrum", "orientation": "vertical", "phi_deg": -7.5,
    "p": 2.25, "tilt_deg": 3.0, "z": 4.5, "width": 0.3,
    "response_scale": "scaled", "map_depth": 9.0, "q_max": 12.0,
    "q_scale": "log", "slab_depth": 7.0,
    **{f"amp{n}": 0.25 * (n + 1) for n in range(6)},
    **{f"bc{n}": 1.5 + n for n in range(6)},
}


def test_other_covers_every_control():
    assert set(OTHER) == set(CONTROLS)
    assert all(OTHER[c] != DEFAULTS[c] for c in CONTROLS)


# -- presets ------------------------------------------------------------------

def test_one_preset_per_figure_of_the_paper():
    figures = {"soln(a)", "soln(b)", "traj", "hhspectrum(a)", "hhspectrum(b)",
               "hhresponse", "solnv", "hvspectrum(a)", "hvspectrum(b)",
               "hvresponse", "hvcontour"}
    named = {name.split(":")[0].removeprefix("Fig. ") for name in FIGURE_PRESETS}
    assert named == figures


@pytest.mark.parametrize("name", list(FIGURE_PRESETS))
def test_preset_sets_every_control(name):
    preset = FIGURE_PRESETS[name]
    assert set(preset) == set(CONTROLS)
    s = Explorer(**OTHER)
    s.apply_figure(name)
    assert s.controls() == preset
    assert s.figure == name
    # The load label follows the amplitudes the preset set.
    amps = {n: preset[f"amp{n}"] for n in range(6)}
    labels = [k for k, (a, w) in LOAD_PRESETS.items()
              if {n: float(a.get(n, 0.0)) for n in range(6)} == amps
              and w == preset["width"]]
    assert s.load == (labels[0] if labels else CUSTOM)


def test_figure_presets_reproduce_the_papers_parameters():
    f = FIGURE_PRESETS
    hh = f["Fig. hhresponse: horizontal, p = 3, scaled"]
    assert (hh["orientation"], hh["p"], hh["amp0"], hh["amp1"]) == \
        ("horizontal", 3.0, 1.0, 1.0)
    assert hh["width"] == pytest.approx(math.sqrt(0.4))
    hv = f["Fig. hvcontour: vertical, P1 = P5 = 2x, map"]
    assert (hv["view"], hv["orientation"], hv["amp0"], hv["amp1"],
            hv["amp5"], hv["width"]) == ("map", "vertical", 0.0, 2.0, 2.0,
                                         0.09)
    sv = f["Fig. solnv: vertical slab, d = 10"]
    assert [sv[f"bc{n}"] for n in (0, 1, 5, 3, 2, 4)] == [4, 2.5, 2.5, 4,
                                                          2.5, 2.5]
    assert sv["slab_depth"] == 10.0
    assert f["Fig. hhspectrum(b): horizontal, p = 1.001, log"]["p"] == 1.001
    assert f["Fig. hvspectrum(b): vertical, p = 1.1"]["p"] == 1.1


def test_changing_a_control_after_a_preset_makes_the_scene_custom():
    s = Explorer()
    s.apply_figure("Fig. hvspectrum(a): vertical, p = 2")
    s.view = "slab"                 # the tab alone does not change the scene
    assert s.figure != CUSTOM
    s.p = 2.5
    assert s.figure == CUSTOM
    with pytest.raises(ValueError, match="figure must be one of"):
        s.apply_figure("Fig. 99")


def test_load_presets_and_label():
    s = Explorer()
    s.load = "vertical P1 = P5 = 2x"
    assert s.amplitudes_all == {0: 0.0, 1: 2.0, 2: 0.0, 3: 0.0, 4: 0.0,
                                5: 2.0}
    assert s.width == 0.09
    s.amp1 = 1.0
    assert s.load == CUSTOM
    assert s.amp5 == 2.0            # relabelling does not touch amplitudes
    s.amp1 = 2.0
    assert s.load == "vertical P1 = P5 = 2x"
    s.width = 0.1
    assert s.load == CUSTOM


# -- URL state ---------------------------------------------------------------

def _url_roundtrip(values):
    src = Explorer()
    src.param.update(**values)            # what the widgets would do
    search = url.encode(src)
    dst = Explorer()
    got, problems = url.decode(search)
    assert problems == []
    url.apply(dst, got)
    return src, dst, search


def test_url_roundtrip_of_every_control():
    src, dst, search = _url_roundtrip(OTHER)
    assert dst.controls() == src.controls() == OTHER
    assert "p=2.25" in search and "orientation=vertical" in search


@pytest.mark.parametrize("name", list(FIGURE_PRESETS)[::3])
def test_url_of_a_preset_names_it(name):
    src, dst, search = _url_roundtrip({"figure": name})
    assert search.startswith("?figure=") and "&" not in search
    assert dst.figure == name and dst.controls() == FIGURE_PRESETS[name]
    src.view = "slab" if src.view != "slab" else "map"   # a tab only
    dst = Explorer()
    url.apply(dst, url.decode(url.encode(src))[0])
    assert dst.figure == name and dst.view == src.view


def test_url_keeps_exact_floats():
    src, dst, _ = _url_roundtrip({"p": 1.0 + 1e-4 + 1e-13, "z": 1 / 3,
                                  "width": math.sqrt(0.4)})
    assert dst.p == 1.0 + 1e-4 + 1e-13 and dst.z == 1 / 3
    assert dst.width == math.sqrt(0.4)


def test_default_scene_has_a_bare_url():
    assert url.encode(Explorer()) == ""


@pytest.mark.parametrize("query, kept, refused", [
    # one bad value never discards the others (issue 11, issue 17)
    ("?phi_deg=45&orientation=rotated", {"orientation": "rotated"},
     ["phi_deg=45 refused: phi_deg is a number from -30 to 0"]),
    ("?z=abc&p=5", {"p": 5.0},
     ["z=abc refused: z is a number from 0.01 to 1000"]),
    ("?tilt_deg=true&phi_deg=false", {},
     ["tilt_deg=true refused: tilt_deg is a number from -30 to 30",
      "phi_deg=false refused: phi_deg is a number from -30 to 0"]),
    ("?view=map&p=1e8", {"view": "map"},
     ["p=1e8 refused: p is a number from 1 to 1001"]),
    ("?p=1e308&z=1e-320&width=1e-300", {},
     ["p=1e308 refused: p is a number from 1 to 1001",
      "z=1e-320 refused: z is a number from 0.01 to 1000",
      "width=1e-300 refused: width is a number from 0.01 to 10"]),
    ("?view=spectrum&q_max=-5&q_scale=log",
     {"view": "spectrum", "q_scale": "log"},
     ["q_max=-5 refused: q_max is a number from 0.1 to 10000"]),
    ("?amp0=1e308&map_depth=nan&bc0=inf", {},
     ["amp0=1e308 refused: amp0 is a number from -100 to 100",
      "map_depth=nan refused: map_depth is a number from 0.5 to 100",
      "bc0=inf refused: bc0 is a number from 0 to 1e+06"]),
    ("?orientation=sideways&q_scale=log", {"q_scale": "log"},
     ["orientation=sideways refused: orientation is one of horizontal, "
      "vertical, rotated"]),
    ("?figure=Fig.+99&color=red&p=2", {"p": 2.0},
     ["figure=Fig. 99 is not a preset: ignored",
      "'color' is not a setting: ignored"]),
])
def test_url_values_are_checked_one_by_one(query, kept, refused):
    values, problems = url.decode(query)
    assert values == kept
    assert problems == refused


def test_huge_digit_strings_never_reach_int():
    digits = "9" * 5000
    values, problems = url.decode(f"?p={digits}&z=2&{digits}=1")
    assert values == {"z": 2.0}
    assert problems == [f"p={digits[:24]}… refused: p is a number from "
                        "1 to 1001",
                        f"'{digits[:24]}…' is not a setting: ignored"]
    values, problems = url.decode("?p=" + "1" * 5000 + "&z=2" * 3000)
    assert values == {} and "too long" in problems[0]


def test_ranges_cover_the_numeric_controls_and_hold_the_defaults():
    numeric = {c for c in CONTROLS if isinstance(DEFAULTS[c], float)}
    assert set(RANGES) == numeric
    for c in numeric:
        lo, hi = RANGES[c]
        assert lo <= DEFAULTS[c] <= hi, c
    for name, preset in FIGURE_PRESETS.items():
        for c in numeric:
            assert RANGES[c][0] <= preset[c] <= RANGES[c][1], (name, c)


def test_history_restores_the_whole_scene():
    s = Explorer(p=2.0, z=5.0, view="map")
    url.apply(s, url.decode("?z=3")[0], reset=True)
    assert s.controls() == {**DEFAULTS, "z": 3.0}


# -- a scene without a page ------------------------------------------------

class Recorder:
    """Records renders (what the page would receive)."""

    def __init__(self):
        self.rendered = []
        self.data = []

    def __call__(self, name, data):
        if name != "_sync":
            self.rendered.append(name)
            self.data.append((name, data))


def make_scene(**values):
    state = Explorer(**values)
    rec = Recorder()
    sc = Scene(state, rec)
    sc.refresh()
    return sc, rec


# -- errors become messages --------------------------------------------------

def test_p_below_one_is_a_message_and_the_scene_goes_on():
    sc, _ = make_scene(view="response", z=1.0)
    assert sc.current["response"].message is None
    sc.state.p = 0.5
    msg = sc.current["response"].message
    assert msg and "p" in msg
    assert sc.current["response"].sources == {}
    sc.state.p = 3.0
    assert sc.current["response"].message is None
    assert np.all(np.isfinite(sc.current["response"].sources["response"]["szz"]))


@pytest.mark.parametrize("changes, part, words", [
    ({"view": "spectrum", "p": 0.0}, "spectrum", "p must be"),
    ({"view": "response", "width": -1.0}, "response", "width"),
    ({"view": "response", "z": -1.0}, "response", "z"),
    ({"view": "spectrum", "q_max": float("nan")}, "spectrum", ""),
    ({"view": "map", "map_depth": -2.0}, "map", "depth"),
    ({"view": "response", "amp0": 0.0, "amp1": 0.0}, "response", "nonzero"),
    ({"view": "phase", "orientation": "vertical"}, "phase", "horizontal"),
])
def test_rejected_input_becomes_a_message(changes, part, words):
    sc, _ = make_scene(view="response")
    sc.state.param.update(**changes)
    msg = sc.current[part].message
    assert msg is not None and words in msg


def test_isotropic_point_readouts_say_why():
    sc, _ = make_scene(view="spectrum", p=1.0)
    ro = sc.current["fixed"].readouts
    assert "isotropic" in ro["D, c"]
    # The spectrum itself is well defined at p = 1.
    assert sc.current["spectrum"].message is None


def test_unexpected_solver_failure_is_reported_not_raised(monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("kaput")

    monkeypatch.setattr(scene_mod, "spectrum", boom)
    sc, _ = make_scene(view="spectrum")
    assert sc.current["spectrum"].message == \
        "The solver failed here (RuntimeError: kaput)."


# -- which parts recompute on which parameter --------------------------------

# The parts each control invalidates, for the default (horizontal) scene.
ALL = {"fixed", "phase", "spectrum", "response", "map", "map_marker", "slab"}
FIX = {"fixed", "phase", "spectrum", "response", "map"}
INVALIDATES = {
    "orientation": ALL - {"map_marker"}, "phi_deg": set(),   # not rotated
    "p": FIX, "tilt_deg": FIX, "z": {"response", "map_marker"},
    "amp0": {"response", "map"}, "amp1": {"response", "map"},
    "amp2": set(), "amp3": set(), "amp4": set(), "amp5": set(),  # not top
    "width": {"response", "map"}, "response_scale": {"response"},
    "map_depth": {"map", "map_marker"}, "q_max": {"spectrum"},
    "q_scale": {"spectrum"},
    "bc0": {"phase", "slab"}, "bc1": {"phase", "slab"},
    "bc3": {"phase", "slab"}, "bc4": {"phase", "slab"},
    "bc2": set(), "bc5": set(),                                # lateral
    "slab_depth": {"phase", "slab"},
}
CHEAP_CHANGES = {"orientation": "vertical", "p": 2.5, "tilt_deg": 2.0,
                 "z": 3.0, "amp0": 0.5, "amp2": 0.5, "width": 0.5,
                 "response_scale": "scaled", "map_depth": 4.0, "q_max": 5.0,
                 "q_scale": "log", "bc0": 2.0, "bc2": 2.0, "bc5": 2.0,
                 "slab_depth": 5.0, "phi_deg": -20.0, "amp5": 1.0}


def test_invalidation_table_covers_every_control():
    assert set(INVALIDATES) == set(CONTROLS) - {"view"}


def _fake_slab(star, top, bottom, depth, z=None, **kw):
    """Stand-in for dfcn.slab in the dispatch test: numerical slab solves
    (vertical star, asymmetric data) are slow, and only the counting
    matters here."""
    z = np.linspace(0.0, depth, 5)
    P = np.ones((6, z.size))
    return SimpleNamespace(star=star, z=z, P=P, sigma_zz=z * 0 + 1.5,
                           sigma_xx=z * 0 + 1,
                           sigma_xz=z * 0, G=None, C=None, kind=None,
                           method="fake", error_estimate=0.0,
                           converged=True, message="")


@pytest.mark.parametrize("view", list(VIEWS))
@pytest.mark.parametrize("control", sorted(CHEAP_CHANGES))
def test_only_visible_dependent_parts_recompute(view, control, monkeypatch):
    monkeypatch.setattr(scene_mod, "slab_profile", _fake_slab)
    sc, rec = make_scene(view=view)
    visible = {n for n, p in PARTS.items() if p.view in (None, view)}
    assert set(rec.rendered) == visible           # first draw: all visible
    before = dict(sc.calls)
    rec.rendered.clear()
    setattr(sc.state, control, CHEAP_CHANGES[control])
    expected = INVALIDATES[control] & visible
    recomputed = {n for n in PARTS if sc.calls[n] != before.get(n, 0)}
    assert recomputed == expected
    assert set(rec.rendered) == expected
    assert all(sc.calls[n] - before.get(n, 0) == 1 for n in expected)


def test_hidden_views_compute_when_shown_and_only_then():
    sc, _ = make_scene(view="spectrum")
    sc.state.p = 2.0
    sc.state.z = 5.0
    assert sc.calls["response"] == 0 and sc.calls["map"] == 0
    sc.state.view = "response"
    assert sc.calls["response"] == 1
    sc.state.view = "spectrum"           # spectrum already up to date
    assert sc.calls["spectrum"] == 2     # first draw + p change
    sc.state.view = "response"           # nothing changed since
    assert sc.calls["response"] == 1


def test_new_depth_reuses_the_cached_solver(monkeypatch):
    made = []
    real = scene_mod.ResponseSolver

    def counted(*a, **k):
        made.append(a)
        return real(*a, **k)

    monkeypatch.setattr(scene_mod, "ResponseSolver", counted)
    sc, _ = make_scene(view="response", z=1.0)
    for z in (0.5, 2.0, 20.0):
        sc.state.z = z
    sc.state.response_scale = "scaled"
    sc.state.view = "map"
    assert len(made) == 1
    assert sc.calls["response"] == 5 and sc.calls["map"] == 1
    sc.state.z = 3.0                      # only the marker moves on the map
    assert sc.calls["map"] == 1 and sc.calls["map_marker"] == 2
    sc.state.p = 2.5
    assert len(made) == 2


def test_rotated_star_angle_counts_only_when_rotated():
    sc, _ = make_scene(view="spectrum", orientation="rotated", phi_deg=-15.0)
    n = sc.calls["spectrum"]
    assert sc.current["spectrum"].message is None
    sc.state.phi_deg = -10.0
    assert sc.calls["spectrum"] == n + 1
    # The rotated star has three top-entering directions: 0, 1, 5.
    sc.state.view = "response"
    k = sc.calls["response"]
    sc.state.amp5 = 0.5
    assert sc.calls["response"] == k + 1


# -- data and export ---------------------------------------------------------

def test_spectrum_marks_decaying_branches_and_low_q_form():
    sc, _ = make_scene(view="spectrum", p=3.0, q_max=10.0, q_scale="linear")
    cols = sc.current["spectrum"].sources["spectrum"]
    q = cols["q"]
    assert q[0] == 0.0 and q[-1] == 10.0
    # Horizontal star: k = 4 branches, two decaying (Eq. linearh, Sec. 4).
    for j in range(4):
        dec = np.isfinite(cols[f"re_dec_{j}"][1:])
        grow = np.isfinite(cols[f"re_grow_{j}"][1:])
        assert np.all(dec ^ grow)
        assert np.all(dec) == (j < 2)
    assert np.all(np.isnan(cols["re_dec_5"]))
    lq = sc.current["spectrum"].sources["spectrum_lowq"]
    D = 4 / (math.sqrt(3) * (9 - 1 / 9))          # Eq. hab
    assert np.allclose(lq["re"], -D * lq["q"] ** 2, rtol=1e-12)
    assert np.allclose(lq["im_p"], lq["q"] / math.sqrt(3), rtol=1e-12)


def test_response_scaled_is_sqrt_z_sigma_against_x_over_z():
    sc, _ = make_scene(view="response", z=4.0, response_scale="raw")
    raw = sc.current["response"].sources["response"]
    sc.state.response_scale = "scaled"
    sc_ = sc.current["response"].sources["response"]
    assert np.allclose(sc_["x"], raw["x"] / 4.0)
    assert np.allclose(sc_["szz"], 2.0 * raw["szz"])
    assert sc.current["response"].meta["labels"][0] == "x / z"


def _tables(text):
    tables, name, rows = {}, None, []
    for line in text.splitlines():
        if line.startswith("# table: "):
            name = line.removeprefix("# table: ").split(" ")[0]
            rows = tables[name] = []
        elif not line.startswith("#") and name:
            rows.append(line)
    return {k: list(csv.DictReader(io.StringIO("\n".join(v))))
            for k, v in tables.items()}


def test_csv_holds_the_data_on_screen_and_the_scene():
    sc, _ = make_scene(view="response", z=2.0)
    text = sc.csv()
    for c in CONTROLS:
        assert f"# {c} = {getattr(sc.state, c)}" in text
    table = _tables(text)["response"]
    cols = sc.current["response"].sources["response"]
    assert len(table) == len(cols["x"])
    for key in ("x", "szz", "sxx", "sxz", "flamant", "asym"):
        got = np.array([float(r[key]) for r in table])
        assert np.array_equal(got, cols[key])      # repr: exact round trip
    assert "# error estimate:" in text


def test_csv_of_the_map_is_long_format():
    sc, _ = make_scene(view="map", map_depth=2.0)
    table = _tables(sc.csv())["map"]
    meta = sc.current["map"].meta
    assert len(table) == len(meta["x"]) * len(meta["z"])
    img = sc.current["map"].sources["map_image"]["image"][0]
    assert float(table[5]["sigma_zz"]) == img[0, 5]


def test_phase_portrait_view_shows_fig_traj():
    s = Explorer()
    s.apply_figure("Fig. traj: P1-P3 phase portrait")
    sc = Scene(s)
    sc.refresh()
    data = sc.current["phase"]
    assert data.message is None
    src = data.sources
    fl = src["phase_fixed_line"]
    assert np.allclose(fl["x"] * fl["y"], 1.0)           # P1 P3 = 1
    assert np.allclose(src["phase_tangent"]["x"] + src["phase_tangent"]["y"],
                       2.0)
    assert len(src["phase_flow"]["xs"]) == len(src["phase_arrows"]["x0"]) > 5
    assert src["phase_point"]["x"][0] == 3.0
    assert src["phase_point"]["y"][0] == pytest.approx(1 / 3)
    # The slab of the preset (P1(0) = P3(d) = 3, d = 10): a line of slope -1
    # from near (3, 1/3) to near (1/3, 3) (type I, Fig. soln(a)).
    tx, ty = src["phase_slab"]["x"], src["phase_slab"]["y"]
    assert np.allclose(tx + ty, tx[0] + ty[0], rtol=1e-9)
    assert tx[0] == pytest.approx(3.0) and ty[-1] == pytest.approx(3.0)
    assert data.readouts["type"] == "I"
    # The window follows the data.
    s.bc0 = s.bc1 = 6.0
    assert sc.current["phase"].meta["window"] == pytest.approx(6.9)


# -- the registry of views ------------------------------------------------------

def test_each_view_is_one_record():
    assert tuple(VIEWS) == VIEW_NAMES
    for name, view in VIEWS.items():
        assert view.parts and all(p.view == name for p in view.parts)
        assert set(view.controls) <= set(CONTROLS)
        assert FIGURE_PRESETS[view.preset]["view"] == name
        assert len(view.explanation) == 2 and all(view.explanation)
        assert callable(view.figures)
    assert set(PARTS) == {"fixed"} | {p.name for v in VIEWS.values()
                                      for p in v.parts}


def test_a_view_depends_only_on_its_controls():
    """Changing a control outside a view's ``controls`` leaves every key of
    the view unchanged (the record says what the view depends on)."""
    for name, view in VIEWS.items():
        for c in set(CHEAP_CHANGES) - set(view.controls):
            s = Explorer(view=name)
            before = [p.key(s) for p in view.parts]
            setattr(s, c, CHEAP_CHANGES[c])
            assert [p.key(s) for p in view.parts] == before, (name, c)


# -- what is drawn is a solution (issue 11 items 4, 7; messages) ---------------

def test_unconverged_slab_is_a_message_not_a_drawing(monkeypatch):
    real = scene_mod.slab_profile

    def unconverged(*a, **k):
        return replace(real(*a, **k), converged=False,
                       message="collocation did not converge: the maximum "
                               "number of mesh nodes is exceeded")

    monkeypatch.setattr(scene_mod, "slab_profile", unconverged)
    sc, _ = make_scene(view="slab")
    data = sc.current["slab"]
    assert data.sources == {}
    assert data.message.startswith("No solution drawn: the numerical slab "
                                   "solve did not converge (collocation did "
                                   "not converge")
    assert data.readouts["converged"] == "NO"
    sc.state.view = "phase"
    phase = sc.current["phase"]
    assert "did not converge" in phase.readouts["slab"]
    assert "phase_slab" in phase.sources
    assert phase.sources["phase_slab"]["x"].size == 0


def test_orientation_applies_the_new_stars_paper_load():
    s = Explorer(view="response")
    assert s.load == "horizontal P0 = P1"
    s.orientation = "vertical"
    assert s.load == "vertical P0 alone"
    assert s.amplitudes_all == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0,
                                5: 0.0} and s.width == 0.09
    s.orientation = "horizontal"
    assert s.load == "horizontal P0 = P1" and s.amp1 == 1.0
    s.amp0 = 2.0                                     # a load of one's own
    s.orientation = "vertical"
    assert s.load == CUSTOM and s.amp0 == 2.0 and s.amp1 == 1.0
    # A URL or a preset setting both keeps what it says.
    s = Explorer()
    s.param.update(orientation="vertical", amp0=0.5)
    assert s.amp0 == 0.5 and s.amp1 == 1.0


def test_load_box_says_what_is_applied():
    sc, _ = make_scene(view="response")
    assert sc.current["response"].readouts["applied load"] == \
        "P0 = 1, P1 = 1 (width 0.6325)"
    sc.state.orientation = "vertical"
    assert sc.current["response"].readouts["applied load"] == \
        "P0 = 1 (width 0.09)"


def test_messages_carry_no_python_reprs():
    assert scene_mod._plain("got minimum np.float64(-1.0) and "
                            "np.int64(3)") == "got minimum -1.0 and 3"
    assert scene_mod._fmt(6.9e-18) == "0"


# -- Panel internals the page relies on ------------------------------------------

def test_panel_debounce_internal():
    """app.views.LiveSlider sets ``Syncable._debounce`` (a Panel internal:
    the milliseconds Panel waits before processing a widget's browser
    change).  If Panel renames or drops it, this fails."""
    import inspect

    import panel as pn
    from panel.reactive import Syncable

    from app.views import LiveSlider
    assert Syncable._debounce == 50
    assert "self._debounce" in inspect.getsource(Syncable._server_change)
    assert issubclass(LiveSlider, pn.widgets.FloatSlider)
    assert "def _change_event(self, doc" in inspect.getsource(Syncable)
    assert "self._change_event(doc)" in \
        inspect.getsource(Syncable._change_coroutine)
    s = LiveSlider(start=0, end=1)
    assert s._debounce == 0            # idle: at once
    s._change_event(None)              # a change was just processed
    assert s._debounce == 50           # queued behind it: coalesce
    s._done -= 1.0
    assert s._debounce == 0


def test_panel_location_internals():
    """app.views.sync_url puts an app.url.InertLocation into
    ``pn.state._locations`` (Panel internal) so that the template's
    Location model never parses the query with Python ints; its
    ``_update_synced`` hook (Panel internal) is what Location runs on every
    change of ``search``."""
    import inspect

    import panel as pn
    from panel.io.location import Location

    assert hasattr(pn.state._locations, "__setitem__")
    assert "self._update_synced" in inspect.getsource(Location.__init__)
    assert "query_params" in inspect.getsource(Location._update_synced)
    loc = url.InertLocation(search="?p=" + "9" * 5000)
    loc.search = "?z=" + "9" * 5000            # Location would raise here
    plain = Location()
    with pytest.raises(ValueError, match="4300"):
        plain.search = "?p=" + "9" * 5000


# -- the curve resolves what is computed (issue 11 item 6) --------------------------

def test_deep_narrow_peaks_are_resolved_on_screen():
    """p = 1001, z = 1000: two peaks 0.64 wide at x = -+c z, c = 1/sqrt(3),
    in a window of +-722; a 1001-point grid drew sigma_zz = 0.62 for a
    peak of 0.74 and the two-Gaussian form at 0.002 for 4.94."""
    sc, _ = make_scene(view="response", p=1001.0, z=1000.0)
    cols = sc.current["response"].sources["response"]
    x, szz, asym = cols["x"], cols["szz"], cols["asym"]
    assert np.all(np.diff(x) > 0)
    c = 1 / math.sqrt(3)
    fine = np.linspace(c * 1000 - 3, c * 1000 + 3, 2001)
    peak = float(np.max(sc.solver()(fine, 1000.0).sigma_zz))
    assert peak == pytest.approx(0.7415, abs=1e-3)
    assert np.max(szz) == pytest.approx(peak, rel=1e-4)
    fine_asym = np.max(sc.solver().asymptote(fine, 1000.0).sigma_zz)
    assert np.nanmax(asym) == pytest.approx(fine_asym, rel=1e-4)
    assert "largest over the points drawn" in \
        sc.current["response"].readouts["error estimate"]


def test_ordinary_response_keeps_one_uniform_grid():
    sc, _ = make_scene(view="response", p=3.0, z=1.0)
    x = sc.current["response"].sources["response"]["x"]
    assert x.size == scene_mod.N_X
    assert np.allclose(np.diff(x), x[1] - x[0])
