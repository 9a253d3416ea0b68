"""dfcn: directed force chain networks (the double-Y model) solved exactly.

The model is that of Socolar, Schaeffer & Claudin, "Directed force chain
networks and stress response in static granular materials", Eur. Phys. J. E.
Equation names in the docstrings (Eq. discretemaster, Eq. solns, ...) are the
paper's LaTeX labels.

Modules, one per piece of physics (engines in private modules beside them):

star      the 6-fold star, the discrete Boltzmann equation, the stress tensor
fixed     the set of uniform fixed points and the two Poisson ratios
linear    the linearisation about a fixed point in Fourier space (Sec. 4)
spectrum  the linearised spectrum kappa(q) and its low-q form (Secs. 4, 5.1)
slab      horizontally uniform slab profiles (Sec. 3)
phase     the P1-P3 phase portrait of the horizontal slab (Fig. traj)
response  the response to a localised load (Secs. 4, 5.1)
nfold     the n-fold linear theory of the appendix
icosa     the 3D icosahedral star (Sec. 5.3)
icosa_response  the 3D star's response to a localised load (beyond the paper)
nonlinear the full nonlinear response to a strong load (beyond the paper)

Results with more than one part are frozen dataclasses with named fields
(those that were tuples or arrays still unpack or act as arrays).  The
public names are listed in ``__all__`` below; the findings behind the
methods are in ``docs/``.
"""

__version__ = "0.1.0"

from .star import Star, Stress, boltzmann, boltzmann_jacobian, stress
from .fixed import (FixedPoint, PoissonRatios, fixed_point,
                    fixed_set_tangent, poisson_ratios)
from .linear import FourierOperator, fourier_operator
from .spectrum import (DecayingModes, LowQ, Spectrum, decaying_modes, low_q,
                       spectrum)
from .nfold import (NFoldModes, NFoldSlab, NFoldStar, NFoldSymmetricBlock,
                    NFoldUnstableMode, nfold_critical_depth, nfold_modes,
                    nfold_most_unstable_mode, nfold_negativity_depth,
                    nfold_slab, nfold_star, nfold_symmetric_block)
from .icosa import (IcosaFixedPoint, IcosaLowQ, IcosaSpectrum, IcosaStar,
                    icosa_boltzmann, icosa_boltzmann_jacobian,
                    icosa_fixed_point, icosa_low_q, icosa_poisson_ratios,
                    icosa_spectrum, icosa_star, icosa_stress)
from .response import (AsymptoticResponse, CostHint, Extent, GaussianLoad,
                       Response, ResponseSolver, SlowBranches,
                       asymptotic_response, flamant, response, slow_branches)
from .icosa_response import (GaussianLoad3D, IcosaLargeDepth, IcosaResponse,
                             IcosaResponseSolver, icosa_large_depth,
                             icosa_response)
from .nonlinear import (NonlinearProgress, NonlinearResponse,
                        NonlinearSolveError, nonlinear_response)
from .slab import SlabConvergenceError, SlabInterior, SlabProfile, slab
from .phase import PhasePortrait, phase_portrait

__all__ = [
    # star
    "Star", "Stress", "boltzmann", "boltzmann_jacobian", "stress",
    # fixed
    "FixedPoint", "PoissonRatios", "fixed_point", "fixed_set_tangent",
    "poisson_ratios",
    # linear
    "FourierOperator", "fourier_operator",
    # spectrum
    "DecayingModes", "LowQ", "Spectrum", "decaying_modes", "low_q",
    "spectrum",
    # nfold
    "NFoldModes", "NFoldSlab", "NFoldStar", "NFoldSymmetricBlock",
    "NFoldUnstableMode", "nfold_critical_depth", "nfold_modes",
    "nfold_most_unstable_mode", "nfold_negativity_depth", "nfold_slab",
    "nfold_star", "nfold_symmetric_block",
    # icosa
    "IcosaFixedPoint", "IcosaLowQ", "IcosaSpectrum", "IcosaStar",
    "icosa_boltzmann", "icosa_boltzmann_jacobian", "icosa_fixed_point",
    "icosa_low_q", "icosa_poisson_ratios", "icosa_spectrum", "icosa_star",
    "icosa_stress",
    # icosa_response
    "GaussianLoad3D", "IcosaLargeDepth", "IcosaResponse", "IcosaResponseSolver",
    "icosa_large_depth", "icosa_response",
    # response
    "AsymptoticResponse", "CostHint", "Extent", "GaussianLoad", "Response",
    "ResponseSolver",
    "SlowBranches", "asymptotic_response", "flamant", "response",
    "slow_branches",
    # nonlinear
    "NonlinearProgress", "NonlinearResponse", "NonlinearSolveError",
    "nonlinear_response",
    # slab
    "SlabConvergenceError", "SlabInterior", "SlabProfile", "slab",
    # phase
    "PhasePortrait", "phase_portrait",
]
