"""roloma: robust whole-body loco-manipulation planning for legged robots with arms.

The method of the RoLoMa paper (Ferrolho et al.): NLP Problem 1 (whole-body trajectory
optimization), Problem 2 (the smallest unrejectable force, SUF, of a trajectory) and
Problem 3 (the trajectory that maximizes it).
"""

import os as _os

# IPOPT's sparse solver (MUMPS) and its BLAS run on small dense blocks: threads only spin and
# contend for the two cores (measured: wall time halved on the hind-foot-lift task). Set
# before CasADi loads its libraries; a value the user set is kept.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
