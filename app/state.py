"""The explorer's scene as a ``param.Parameterized`` (no Panel import).

Every control of the page is a parameter of :class:`Explorer`, stored in the
physical units the solver takes (``p``, ``z``, ``width``, ... not their
logarithms), so that the URL of a scene reads ``?p=3&z=10&...``.  The
widgets show some of them on logarithmic sliders (see ``app.views``).

Two selectors are shortcuts that set other parameters and are not part of the
scene itself (so they are not put into the URL):

``figure``
    one preset per figure of the paper; it sets *every* control
    (:data:`CONTROLS`) and the active view.  Changing any control afterwards
    shows the scene as ``CUSTOM``.
``load``
    the paper's three localised loads (Fig. hhresponse, Eq. vpertchoices);
    it sets the amplitudes ``amp0 .. amp5`` and the ``width``.  Its label
    follows the amplitudes: it reads ``"custom"`` unless they equal a preset.
    Changing the star's orientation applies the new star's paper load
    (:data:`STAR_LOADS`) when a paper load was applied.

Load amplitudes and slab boundary densities are kept for all six directions;
the ones that matter are those entering the medium for the current star
(``star.top`` for the load; ``star.top`` at ``z = 0`` and ``star.bottom`` at
``z = depth`` for the slab).  The others are ignored, and their widgets hidden.
"""

from __future__ import annotations

import math

import param

__all__ = ["Explorer", "VIEW_NAMES", "RANGES", "STAR_LOADS", "CONTROLS", "FIGURE_PRESETS", "LOAD_PRESETS",
           "CUSTOM", "DEFAULTS"]

#: The views (tabs) of the page, in order (their records:
#: ``app.scene.VIEWS``).
VIEW_NAMES = ("phase", "spectrum", "response", "map", "slab")

#: Label of a scene (or load) that matches no preset.
CUSTOM = "custom"

#: The paper's localised loads: entering-chain amplitudes and Gaussian width
#: (p_n(x, 0) = amp_n exp(-(x / width)^2)).  Fig. hhresponse uses the paper's
#: Fourier weights a_j = exp(-q^2 / 10), i.e. width sqrt(0.4);
#: Eq. vpertchoices uses width 0.09.  Amplitudes are in units of epsilon.
LOAD_PRESETS = {
    "horizontal P0 = P1": ({0: 1.0, 1: 1.0}, math.sqrt(0.4)),
    "vertical P0 alone": ({0: 1.0}, 0.09),
    "vertical P1 = P5 = 2x": ({1: 2.0, 5: 2.0}, 0.09),
}


def _amps(mapping):
    return {f"amp{n}": float(mapping.get(n, 0.0)) for n in range(6)}


def _bcs(values):
    return {f"bc{n}": float(v) for n, v in enumerate(values)}


#: The default scene: every control (the presets start from it).
DEFAULTS = {
    "view": "response",
    "orientation": "horizontal",
    "phi_deg": -15.0,
    "p": 3.0,
    "tilt_deg": 0.0,
    "z": 1.0,
    **_amps(LOAD_PRESETS["horizontal P0 = P1"][0]),
    "width": LOAD_PRESETS["horizontal P0 = P1"][1],
    "response_scale": "raw",
    "map_depth": 6.0,
    "q_max": 10.0,
    "q_scale": "linear",
    # Slab: P_n at z = 0 for entering-at-top directions, at z = depth for
    # entering-at-bottom ones (lateral ones are unused).
    **_bcs([3.0, 3.0, 1.0, 3.0, 3.0, 1.0]),
    "slab_depth": 10.0,
}

#: The controls: the parameters that make up a scene (and the URL).
CONTROLS = tuple(DEFAULTS)

#: The range of every numeric control (the sliders' ends; the URL is held
#: to them): ``{control: (low, high)}``, both included.
RANGES = {
    "phi_deg": (-30.0, 0.0), "p": (1.0, 1001.0),
    "tilt_deg": (-30.0, 30.0), "z": (0.01, 1000.0), "width": (0.01, 10.0),
    "map_depth": (0.5, 100.0), "q_max": (0.1, 1e4),
    "slab_depth": (0.01, 1000.0),
    **{f"amp{n}": (-100.0, 100.0) for n in range(6)},
    **{f"bc{n}": (0.0, 1e6) for n in range(6)},
}

#: The paper's load for each star (Fig. hhresponse, Eq. vpertchoices): a
#: change of orientation applies it when a paper load was applied before.
STAR_LOADS = {"horizontal": "horizontal P0 = P1",
              "vertical": "vertical P0 alone"}


def _preset(**changes):
    unknown = set(changes) - set(DEFAULTS)
    if unknown:  # pragma: no cover - guards the table below
        raise KeyError(f"unknown controls in preset: {sorted(unknown)}")
    return {**DEFAULTS, **changes}


def _load(name):
    amps, width = LOAD_PRESETS[name]
    return {**_amps(amps), "width": width}


#: One preset per figure of the paper; each sets every control.
FIGURE_PRESETS = {
    "Fig. soln(a): slab, G > 2 (tanh)": _preset(
        view="slab", orientation="horizontal",
        **_bcs([3.0, 3.0, 1.0, 3.0, 3.0, 1.0]), slab_depth=10.0),
    "Fig. soln(b): slab, G < 2 (tan)": _preset(
        view="slab", orientation="horizontal",
        **_bcs([0.5, 0.5, 1.0, 0.5, 0.5, 1.0]), slab_depth=100.0),
    "Fig. traj: P1-P3 phase portrait": _preset(
        view="phase", orientation="horizontal", p=3.0,
        **_bcs([3.0, 3.0, 1.0, 3.0, 3.0, 1.0]), slab_depth=10.0),
    "Fig. hhspectrum(a): horizontal, p = 3": _preset(
        view="spectrum", orientation="horizontal", p=3.0, q_max=10.0,
        q_scale="linear"),
    "Fig. hhspectrum(b): horizontal, p = 1.001, log": _preset(
        view="spectrum", orientation="horizontal", p=1.001, q_max=100.0,
        q_scale="log"),
    "Fig. hhresponse: horizontal, p = 3, scaled": _preset(
        view="response", orientation="horizontal", p=3.0, z=10.0,
        **_load("horizontal P0 = P1"), response_scale="scaled"),
    "Fig. solnv: vertical slab, d = 10": _preset(
        view="slab", orientation="vertical",
        **_bcs([4.0, 2.5, 2.5, 4.0, 2.5, 2.5]), slab_depth=10.0),
    "Fig. hvspectrum(a): vertical, p = 2": _preset(
        view="spectrum", orientation="vertical", p=2.0, q_max=10.0,
        q_scale="linear"),
    "Fig. hvspectrum(b): vertical, p = 1.1": _preset(
        view="spectrum", orientation="vertical", p=1.1, q_max=10.0,
        q_scale="linear"),
    "Fig. hvresponse: vertical, P0 load, z = 1": _preset(
        view="response", orientation="vertical", p=2.0, z=1.0,
        **_load("vertical P0 alone"), response_scale="raw"),
    "Fig. hvcontour: vertical, P1 = P5 = 2x, map": _preset(
        view="map", orientation="vertical", p=2.0, z=2.0,
        **_load("vertical P1 = P5 = 2x"), map_depth=6.0),
}


class Explorer(param.Parameterized):
    """The state of one explorer session.

    Parameters are the controls of :data:`CONTROLS` plus the two preset
    selectors ``figure`` and ``load``.  Values are not range-checked here
    beyond their type: the solver decides what is physical and its
    ``ValueError`` is shown on the page.
    """

    figure = param.Selector(default=CUSTOM,
                            objects=[CUSTOM, *FIGURE_PRESETS],
                            doc="Preset reproducing a figure of the paper.")
    view = param.Selector(default=DEFAULTS["view"], objects=list(VIEW_NAMES),
                          doc="The visible view (tab).")

    orientation = param.Selector(default=DEFAULTS["orientation"],
                                 objects=["horizontal", "vertical", "rotated"],
                                 doc="Orientation of the 6-fold star.")
    phi_deg = param.Number(default=DEFAULTS["phi_deg"], bounds=(-30.0, 0.0),
                           doc="Rotation phi of a rotated star (degrees; "
                               "-30 is horizontal, 0 vertical).")
    p = param.Number(default=DEFAULTS["p"], softbounds=(1.0, 1001.0),
                     doc="Fixed point: P1 = p on the unsheared fixed line "
                         "(p = 1: the isotropic point).")
    tilt_deg = param.Number(default=DEFAULTS["tilt_deg"],
                            softbounds=(-30.0, 30.0),
                            doc="Tilt of the fixed point off the unsheared "
                                "line (degrees), general fixed set.")
    z = param.Number(default=DEFAULTS["z"], softbounds=(0.01, 1000.0),
                     doc="Depth of the response profile.")

    amp0 = param.Number(default=DEFAULTS["amp0"], doc="Load amplitude, P0.")
    amp1 = param.Number(default=DEFAULTS["amp1"], doc="Load amplitude, P1.")
    amp2 = param.Number(default=DEFAULTS["amp2"], doc="Load amplitude, P2.")
    amp3 = param.Number(default=DEFAULTS["amp3"], doc="Load amplitude, P3.")
    amp4 = param.Number(default=DEFAULTS["amp4"], doc="Load amplitude, P4.")
    amp5 = param.Number(default=DEFAULTS["amp5"], doc="Load amplitude, P5.")
    width = param.Number(default=DEFAULTS["width"], softbounds=(0.01, 10.0),
                         doc="Gaussian width w of the load exp(-(x/w)^2).")
    load = param.Selector(default="horizontal P0 = P1",
                          objects=[*LOAD_PRESETS, CUSTOM],
                          doc="Preset of the paper's loads.")

    response_scale = param.Selector(default=DEFAULTS["response_scale"],
                                    objects=["raw", "scaled"],
                                    doc="Raw sigma(x), or sqrt(z) sigma "
                                        "against x / z (Fig. hhresponse(b)).")
    map_depth = param.Number(default=DEFAULTS["map_depth"],
                             softbounds=(0.5, 100.0),
                             doc="Largest depth of the response map.")
    q_max = param.Number(default=DEFAULTS["q_max"], softbounds=(0.1, 1e4),
                         doc="Largest wavenumber of the spectrum.")
    q_scale = param.Selector(default=DEFAULTS["q_scale"],
                             objects=["linear", "log"],
                             doc="Axes of the spectrum plot.")

    bc0 = param.Number(default=DEFAULTS["bc0"], doc="Slab boundary density P0.")
    bc1 = param.Number(default=DEFAULTS["bc1"], doc="Slab boundary density P1.")
    bc2 = param.Number(default=DEFAULTS["bc2"], doc="Slab boundary density P2.")
    bc3 = param.Number(default=DEFAULTS["bc3"], doc="Slab boundary density P3.")
    bc4 = param.Number(default=DEFAULTS["bc4"], doc="Slab boundary density P4.")
    bc5 = param.Number(default=DEFAULTS["bc5"], doc="Slab boundary density P5.")
    slab_depth = param.Number(default=DEFAULTS["slab_depth"],
                              softbounds=(0.01, 1000.0),
                              doc="Depth d of the slab.")

    def __init__(self, **params):
        self._applying = False
        self._relabeling = False
        super().__init__(**params)
        self.param.watch(self._on_figure, ["figure"])
        self.param.watch(self._on_load, ["load"])
        self.param.watch(self._on_controls, [c for c in CONTROLS
                                             if c != "view"])
        self._label_load()

    # -- presets -----------------------------------------------------------
    def apply_figure(self, name):
        """Set every control to the preset of figure ``name``."""
        if name not in FIGURE_PRESETS:
            raise ValueError(f"figure must be one of {list(FIGURE_PRESETS)}; "
                             f"got {name!r}")
        self.figure = name

    def _on_figure(self, event):
        if event.new == CUSTOM:
            return
        self._applying = True
        try:
            self.param.update(**FIGURE_PRESETS[event.new])
        finally:
            self._applying = False
        self._label_load()

    def _on_load(self, event):
        if event.new == CUSTOM or self._relabeling:
            return
        amps, width = LOAD_PRESETS[event.new]
        self.param.update(**_amps(amps), width=width)

    def _on_controls(self, *events):
        if not self._applying and self.figure != CUSTOM:
            self.figure = CUSTOM
        names = {e.name for e in events}
        load_set = any(n.startswith("amp") or n == "width" for n in names)
        if "orientation" in names and not load_set and not self._applying:
            self._follow_star()
        elif load_set:
            self._label_load()

    def _follow_star(self):
        """The paper's load of the new star, if a paper load was applied
        (amplitudes are kept by direction index otherwise: a horizontal
        load under the vertical star would be another, asymmetric load)."""
        paper = STAR_LOADS.get(self.orientation)
        if paper is not None and self.load not in (CUSTOM, paper) \
                and not self.load.startswith(self.orientation):
            self.load = paper

    def _label_load(self):
        current = {n: self.amplitudes_all[n] for n in range(6)}
        for name, (amps, width) in LOAD_PRESETS.items():
            if current == {n: float(amps.get(n, 0.0)) for n in range(6)} \
                    and self.width == width:
                break
        else:
            name = CUSTOM
        if self.load != name:
            # Relabel only: the amplitudes already are what they are.
            self._relabeling = True
            try:
                self.load = name
            finally:
                self._relabeling = False

    # -- derived -----------------------------------------------------------
    @property
    def amplitudes_all(self):
        """``{n: amp_n}`` for all six directions."""
        return {n: float(getattr(self, f"amp{n}")) for n in range(6)}

    @property
    def boundary_all(self):
        """``{n: bc_n}`` for all six directions."""
        return {n: float(getattr(self, f"bc{n}")) for n in range(6)}

    @property
    def star_spec(self):
        """What :class:`dfcn.Star` takes: a name or the angle phi (radians)."""
        if self.orientation == "rotated":
            return math.radians(self.phi_deg)
        return self.orientation

    def controls(self):
        """The current scene: ``{control: value}`` for every control."""
        return {c: getattr(self, c) for c in CONTROLS}
