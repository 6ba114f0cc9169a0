"""Where numba caches maglab's compiled kernels: a folder named after their sources.

numba's on-disk cache checks only the source file of each compiled function, not the files of
the functions it calls; after an edit of a callee (the plant kernels, say) a caller could load
stale machine code. The cache folder is therefore keyed by a hash of every module with compiled
code, so a change anywhere starts a fresh cache. ``NUMBA_CACHE_DIR`` set by the user wins.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["configure"]

_MODULES = ("vecmath.py", "smallmat.py", "sim/integrate.py", "sim/compiled_loop.py",
            "sim/one_lane.py", "sim/kernel_inputs.py", "sim/batch.py", "sim/run_numbers.py",
            "sim/scratch.py", "sim/packed_records.py", "estimation/_compiled.py",
            "linear/form_kernels.py")
#: plus every module of the plants layer itself (the family kernels, their parameter vectors
#: and the registry that names them), not its sub-packages
_GLOBS = ("plants/*.py",)


def configure() -> None:
    """Point numba's cache at ``~/.cache/maglab/numba-<hash>`` unless the user chose one."""
    import numba

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    paths = [root / rel for rel in _MODULES]
    paths += sorted(p for pattern in _GLOBS for p in root.glob(pattern))
    for path in paths:
        digest.update(path.read_bytes() if path.exists() else str(path.name).encode())
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "maglab"
        folder = base / f"numba-{digest.hexdigest()[:16]}"
        folder.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError, KeyError):  # no or read-only home: numba's default
        return
    numba.config.CACHE_DIR = str(folder)


configure()
