"""The compiled kernels (numba): the cell list (grid), the per-tick passes over the robots
(motion), what a tick records of them (ledger) and the searches (search)."""
