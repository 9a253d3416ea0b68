"""The Jacobian of Eq. discretemaster in mpmath, for the independent
high-precision references of the spectrum and response tests.

One definition serves the tests and the benchmarks: it lives in
``benchmarks/references.py`` (written out from the paper term by term, not
from :func:`dfcn.boltzmann_jacobian`) and is re-exported here.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from references import mp_jacobian  # noqa: E402

__all__ = ["mp_jacobian"]
