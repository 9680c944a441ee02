"""The compiled kernels (numba): the cell list (grid), the per-tick passes over the robots
(motion), what a tick records of them (ledger) and the searches (search)."""

from swarmlog.numba_setup import prepare

prepare()  # the CLI's processes: numba without its BLAS probe (swarmlog/numba_setup.py)
