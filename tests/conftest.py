"""The suite runs the kernels through numba's JIT, as it always has, whatever a user's cache
holds (SWARMLOG_AOT=off unless the caller set it): the kernels compiled ahead of time
(swarmlog/aot.py) are tested apart, in processes of their own, by test_aot.py."""

import os

os.environ.setdefault("SWARMLOG_AOT", "off")
