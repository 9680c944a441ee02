"""Build swarmlog's kernels ahead of time into one extension module (swarmlog/aot.py runs this
in a child process, with SWARMLOG_AOT=off): `python -m swarmlog.aot_build DIR`."""

from __future__ import annotations

import importlib
import sys
import warnings
from pathlib import Path

from swarmlog import DISK_ERRNOS, aot, numba_setup


def build(out: str) -> None:
    """Every declared version of every kernel (numba_setup.REGISTRY, filled by importing
    aot.KERNEL_MODULES), compiled by numba.pycc for this processor into `out`."""
    warnings.simplefilter("ignore")  # pycc's pending deprecation
    from numba.core.typing import signature
    from numba.pycc import CC

    for m in aot.KERNEL_MODULES:
        importlib.import_module(m)
    cc = CC(aot.MODULE)
    cc.output_dir = out
    cc.target_cpu = "host"  # as numba's JIT compiles (pycc's default is a generic processor)
    for k in numba_setup.REGISTRY:
        for i, sig in enumerate(k.aot):
            args, ret = aot.parse(sig)
            cc.export(aot.export_name(k.module, k.name, i),
                      signature(aot.numba_type(ret), *map(aot.numba_type, args)))(k.fn)
    Path(out).mkdir(parents=True, exist_ok=True)
    cc.compile()


def main(out: str) -> int:
    """Build, and say how it ended: 0, aot.TRANSIENT (a full disk: try again later), or 1."""
    try:
        build(out)
    except Exception as e:  # noqa: BLE001 - one line for the parent, whatever failed
        full = getattr(e, "errno", None) in DISK_ERRNOS or "No space left" in str(e)
        print(f"{type(e).__name__}: {e}".splitlines()[0], file=sys.stderr)
        return aot.TRANSIENT if full else 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
