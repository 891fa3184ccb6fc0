"""kinserve: a Pinocchio-backed robot kinematics service."""

import os

# One BLAS thread per computing thread, set before anything imports numpy: the service's matrices are small (6×n,
# or a batch's (4B, 4) @ (4, 4)) and it splits batches itself (KINSERVE_THREADS); OpenBLAS's own threads spun on
# the cores the compute threads need (a batch of 10 000 poses' product: 18 ms against 1.6 ms with one thread,
# on a loaded 2-core machine). A value in the environment is kept.
for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

__version__ = "0.1.0"
