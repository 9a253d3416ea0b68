"""dfcn: directed force chain networks (the double-Y model) solved exactly.

The model is that of Socolar, Schaeffer & Claudin, "Directed force chain
networks and stress response in static granular materials", Eur. Phys. J. E.
Equation names in the docstrings (Eq. discretemaster, Eq. solns, ...) are the
paper's LaTeX labels.

Modules, one per piece of physics:

star      the 6-fold star, the discrete Boltzmann equation, the stress tensor
fixed     the set of uniform fixed points and the two Poisson ratios
slab      horizontally uniform slab profiles (Sec. 3)
phase     the P1-P3 phase portrait of the horizontal slab (Fig. traj)
spectrum  the linearised spectrum kappa(q) and its low-q form (Secs. 4, 5.1)
response  the response to a localised load (Secs. 4, 5.1)
nfold     the n-fold linear theory of the appendix
icosa     the 3D icosahedral star (Sec. 5.3)

The public functions are re-exported here; ``dfcn.slab`` etc. are the
functions, the modules stay reachable as ``dfcn.slab`` only through
``sys.modules`` / ``from dfcn.slab import ...``.
"""

__version__ = "0.1.0"

def __getattr__(name):
    # The public names are the re-exported functions and classes below;
    # __all__ is derived from them so that it cannot drift.
    if name == "__all__":
        return sorted(k for k, v in globals().items()
                      if not k.startswith("_") and callable(v)
                      and getattr(v, "__module__", "").startswith("dfcn."))
    raise AttributeError(f"module 'dfcn' has no attribute {name!r}")


from .star import Star, Stress, boltzmann, boltzmann_jacobian, stress  # noqa: E402
from .fixed import FixedPoint, fixed_point, fixed_set_tangent, poisson_ratios  # noqa: E402
# Solver modules: one import line each, appended below.
from .spectrum import DecayingModes, LowQ, decaying_modes, low_q, spectrum  # noqa: E402
from .nfold import NFoldModes, NFoldSlab, NFoldStar, NFoldSymmetricBlock, NFoldUnstableMode, nfold_critical_depth, nfold_modes, nfold_most_unstable_mode, nfold_negativity_depth, nfold_slab, nfold_star, nfold_symmetric_block  # noqa: E402
from .icosa import IcosaFixedPoint, IcosaLowQ, IcosaSpectrum, IcosaStar, icosa_boltzmann, icosa_boltzmann_jacobian, icosa_fixed_point, icosa_low_q, icosa_poisson_ratios, icosa_spectrum, icosa_star, icosa_stress  # noqa: E402
from .response import GaussianLoad, Response, ResponseSolver, asymptotic_response, flamant, response  # noqa: E402
from .slab import SlabProfile, slab  # noqa: E402
from .phase import PhasePortrait, phase_portrait  # noqa: E402
