"""The compiled kernels (numba): the cell list (grid), the per-tick passes over the robots
(motion) and the searches (search)."""
