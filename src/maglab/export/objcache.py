"""Compiled objects of an export's design-independent sources (DAQP's C library), cached.

DAQP's sources do not depend on the design (every size is in its workspace), so their
objects are compiled once per compiler, flags and source text and reused by every build of
every MPC export (host library, targets, footprints): an MPC build then compiles only its
own ``NAME.c`` (~0.3 s instead of ~15 s for DAQP's eleven files here).

The cache is ``$MAGLAB_CACHE_DIR`` or ``~/.cache/maglab``, under ``c-objects/<key>/`` (a
private temporary folder when that is not writable); the
key hashes the compiler's resolved path, size and modification time, the flags and every
source file's text. An entry is built in a temporary folder and renamed into place (two
builds racing both succeed; the second's copy is discarded).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from maglab.errors import MaglabError

__all__ = ["cache_root", "cached_objects"]


def cache_root() -> Path:
    """The cache folder (``$MAGLAB_CACHE_DIR`` or ``~/.cache/maglab``)."""
    env = os.environ.get("MAGLAB_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "maglab"


def _key(compiler: str, flags, sources, headers) -> str:
    h = hashlib.sha256()
    path = shutil.which(compiler) or compiler
    try:
        st = os.stat(path)
        h.update(f"{os.path.realpath(path)}|{st.st_size}|{st.st_mtime_ns}".encode())
    except OSError:
        h.update(path.encode())
    # include folders are per build (temporary): the headers' text is hashed instead
    h.update("\0".join(f for f in flags if not f.startswith("-I")).encode())
    for src in (*sources, *headers):
        h.update(b"\0" + Path(src).name.encode() + b"\0" + Path(src).read_bytes())
    return h.hexdigest()[:24]


def cached_objects(compiler: str, flags, sources, *, headers=(), timeout: float = 600.0
                   ) -> list[Path]:
    """Object files of ``sources`` (paths) compiled with ``compiler flags -c``; from the
    cache when present, else compiled into it. ``flags`` must hold every include directory
    and define the sources need; ``headers`` (paths) are hashed into the key with them."""
    sources = [Path(s) for s in sources]
    if not sources:
        return []
    flags = list(flags)
    entry = cache_root() / "c-objects" / _key(compiler, flags, sources, headers)
    objs = [entry / (s.stem + ".o") for s in sources]
    if all(o.is_file() for o in objs):
        return objs
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry.parent))
    except OSError:  # no writable cache folder: a private one for this process
        entry = Path(tempfile.mkdtemp(prefix="maglab-c-objects-")) / entry.name
        objs = [entry / (s.stem + ".o") for s in sources]
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry.parent))
    try:
        # one compiler process per source, as many at once as there are cores (make -j)
        def compile_one(src: Path):
            return subprocess.run([compiler, *flags, "-c", str(src)], cwd=tmp,
                                  capture_output=True, text=True, timeout=timeout)

        try:
            with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
                procs = list(pool.map(compile_one, sources))
        except subprocess.TimeoutExpired as exc:
            raise MaglabError(f"{compiler}: timed out after {timeout} s on the QP solver's "
                              "sources") from exc
        failed = [p for p in procs if p.returncode != 0]
        if failed:
            raise MaglabError(f"{compiler} failed on the QP solver's sources: "
                              f"{failed[0].stderr.strip()[:3000]}")
        try:
            os.replace(tmp, entry)
        except OSError:  # another build put it there first
            if not all(o.is_file() for o in objs):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return objs
