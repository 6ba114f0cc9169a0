"""Recording of a rig run: nothing lost.

The loop writes each sample as one row of float64 into a preallocated ring buffer
(:class:`SampleRing`; no allocation, no lock: it publishes the row count after writing). A
writer thread (:class:`Recorder`) appends the new rows to ``DIR/samples.f64`` at least every
``flush_period`` (50 ms) and hands them to the OS at once, so that after a ``kill -9`` of the
loop every sample up to the last flush is on disk. ``DIR/run.json`` (written first) holds the
columns and the run's description; :func:`finalize` turns the two into the rig's ``logouts``
``.mat`` layout (14 x N, ``../shared/data/inteco-mls/README.md``), ``.npz``, ``.csv`` and a JSON
sidecar; :func:`recover` does the same after a crash.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np

from maglab.errors import DataFormatError, ParameterError

__all__ = ["SampleRing", "Recorder", "columns_for", "finalize", "recover", "logouts_array",
           "RAW_NAME", "HEADER_NAME", "json_clean"]

RAW_NAME = "samples.f64"
HEADER_NAME = "run.json"


def columns_for(meas_names, cmd_names, state_names) -> list[str]:
    """Names of the recorded columns, in order."""
    return (["k", "t", "r"] + [f"y_{n}" for n in meas_names] + [f"u_{n}" for n in cmd_names]
            + [f"xhat_{n}" for n in state_names]
            + ["rig_time", "seq", "status", "wake_latency", "compute", "rtt", "missed",
               "valid"])


class SampleRing:
    """``capacity`` rows of ``width`` float64; ``count`` rows written so far (all time)."""

    def __init__(self, capacity: int, width: int) -> None:
        self.data = np.zeros((capacity, width))
        self.capacity = capacity
        self.count = 0
        self.shared = None  # the rows in shared memory (share()), else None
        self._published = None

    def share(self) -> dict:
        """Keep the rows in shared memory from now on, for a reader in another process (the
        live page: :mod:`maglab.rig.shared_ring`); returns where a reader finds them. Only
        before the first row. Raises ``OSError`` when the system has no shared memory files
        (the ring stays private)."""
        if self.count:
            raise RuntimeError("SampleRing.share: only before the first row")
        if self.shared is None:
            from maglab.rig.shared_ring import SharedRows

            self.shared = SharedRows(self.capacity, self.data.shape[1])
            self.data = self.shared.data
            self._published = self.shared.published
        return self.shared.descriptor()

    def row(self) -> np.ndarray:
        """The next row to fill (a view); call :meth:`commit` once it is filled."""
        return self.data[self.count % self.capacity]

    def commit(self) -> None:
        self.count += 1
        if self._published is not None:  # the row count for a reader in another process
            self._published[0] = self.count

    def copy_range(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start..stop-1`` (all time indices; must still be in the ring)."""
        a, b = start % self.capacity, stop % self.capacity
        if stop - start <= 0:
            return self.data[:0].copy()
        if a < b:
            return self.data[a:b].copy()
        return np.concatenate([self.data[a:], self.data[:b]])


class Recorder(threading.Thread):
    """Writer thread: ring rows -> ``DIR/samples.f64`` every ``flush_period`` [s]."""

    def __init__(self, ring: SampleRing, directory, header: dict, *,
                 flush_period: float = 0.05) -> None:
        super().__init__(name="maglab-rig-recorder", daemon=True)
        self.ring = ring
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        raw = self.dir / RAW_NAME
        if raw.exists():
            raise ParameterError(f"--out {self.dir}: already holds a run ({RAW_NAME}); finalize "
                                 "it with `maglab rig recover` or choose another directory")
        _write_json(self.dir / HEADER_NAME, header)
        self.fh = open(raw, "wb", buffering=0)  # noqa: SIM115 (closed in run())
        self.flush_period = flush_period
        self.written = 0
        self.overflow = 0
        self.max_gap = 0.0
        self._halt = threading.Event()

    def run(self) -> None:
        from maglab.rig.realtime import helper_thread_priority, join_the_loops_cpu

        helper_thread_priority()
        join_the_loops_cpu()  # its writes hold the interpreter: never on a core that can stall
        last = time.monotonic()
        while not self._halt.wait(self.flush_period):
            self._flush()
            now = time.monotonic()
            self.max_gap = max(self.max_gap, now - last)
            last = now
        self._flush()
        self.fh.close()

    def _flush(self) -> None:
        head = self.ring.count
        start = self.written
        if head - start > self.ring.capacity:  # the writer fell behind: rows overwritten
            self.overflow += head - start - self.ring.capacity
            start = head - self.ring.capacity
        if head > start:
            rows = self.ring.copy_range(start, head)
            self.fh.write(rows.astype("<f8").tobytes())  # unbuffered: in the OS at once
            self.written = head

    def close(self) -> None:
        self._halt.set()
        self.join(timeout=5.0)


def _write_json(path: Path, obj) -> None:
    from maglab.outputs import write_text

    write_text(path, json.dumps(json_clean(obj), indent=2, allow_nan=False, default=_jsonable))


def json_clean(obj):
    """``obj`` with non-finite floats as ``None`` and numpy scalars as Python ones."""
    if isinstance(obj, dict):
        return {k: json_clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def read_raw(directory) -> tuple[dict, np.ndarray]:
    """``(header, rows)`` of a run directory (a partial last row is dropped)."""
    d = Path(directory)
    hp, rp = d / HEADER_NAME, d / RAW_NAME
    if not hp.is_file() or not rp.is_file():
        raise DataFormatError(f"{d}: not a rig run directory (needs {HEADER_NAME} and "
                              f"{RAW_NAME})")
    header = json.loads(hp.read_text())
    width = len(header["columns"])
    raw = np.fromfile(rp, dtype="<f8")
    n = raw.size // width
    return header, raw[: n * width].reshape(n, width)


def logouts_array(header: dict, rows: np.ndarray) -> np.ndarray:
    """The 14 x N ``logouts`` array of the rig's logs: time, reference, z, v (the rig's
    numerical derivative of z), I1, I2, U1, U2, estimated z, v, I1, I2, U1, U2 again (as
    sent), on the full grid of periods from the first to the last sample. Samples the loop
    skipped (missed deadlines) and samples without a measurement hold the command (as the rig
    did) and interpolate the measured and estimated signals linearly; the ``.npz``/``.csv``
    keep the rows as recorded (``valid``, ``missed``). Signals the rig does not have are 0
    (I2 on a single-coil rig)."""
    cols = {c: i for i, c in enumerate(header["columns"])}
    Ts = float(header["period"])
    if rows.shape[0] == 0:
        return np.zeros((14, 0))
    k = rows[:, cols["k"]].astype(np.int64)
    grid = np.arange(k[0], k[-1] + 1)
    valid = rows[:, cols["valid"]] > 0
    if not valid.any():
        valid[:] = True

    def measured(name, default=0.0):
        if name not in cols:
            return np.full(grid.size, default)
        v = rows[:, cols[name]]
        ok = valid & np.isfinite(v)
        if not ok.any():
            return np.full(grid.size, np.nan)
        return np.interp(grid, k[ok], v[ok])

    def held(name, default=0.0):
        if name not in cols:
            return np.full(grid.size, default)
        idx = np.searchsorted(k, grid, side="right") - 1
        return rows[np.clip(idx, 0, None), cols[name]]

    z = measured("y_z")
    v = np.zeros(grid.size)
    if grid.size > 1:
        v[1:] = np.diff(z) / Ts
    return np.vstack([grid * Ts, held("r"), z, v, measured("y_I1"), measured("y_I2"),
                      held("u_U1"), held("u_U2"), measured("xhat_z", np.nan),
                      measured("xhat_v", np.nan), measured("xhat_I1", np.nan),
                      measured("xhat_I2"), held("u_U1"), held("u_U2")])


def finalize(directory, *, summary: dict | None = None, stem: str | None = None,
             keep_raw: bool = False) -> list[str]:
    """Write ``STEM.mat`` (``logouts``), ``STEM.npz``, ``STEM.csv`` and ``STEM.json`` from the
    run directory; returns the paths. ``summary`` (status, trip, timing, ...) goes into the
    sidecar with the header."""
    from scipy.io import savemat

    from maglab.outputs import atomic_output

    d = Path(directory)
    header, rows = read_raw(d)
    stem = stem or header.get("stem") or "run"
    files = []
    valid = rows[:, header["columns"].index("valid")] > 0 if rows.size else np.zeros(0, bool)
    mat = d / f"{stem}.mat"
    with atomic_output(mat) as tmp:
        savemat(tmp, {"logouts": logouts_array(header, rows)})
    files.append(str(mat))
    names = header["columns"]
    npz = d / f"{stem}.npz"
    with atomic_output(npz) as tmp:
        np.savez_compressed(tmp, **{n: rows[:, i] for i, n in enumerate(names)})
    files.append(str(npz))
    csv = d / f"{stem}.csv"
    with atomic_output(csv) as tmp:
        np.savetxt(tmp, rows, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    files.append(str(csv))
    side = {**header, **(summary or {}), "samples_recorded": int(rows.shape[0]),
            "samples_without_measurement": int((~valid).sum()), "files": files + [
                str(d / f"{stem}.json")]}
    _write_json(d / f"{stem}.json", side)
    files.append(str(d / f"{stem}.json"))
    if not keep_raw:
        (d / RAW_NAME).unlink()
    return files


def recover(directory) -> tuple[list[str], dict]:
    """Finalize a run whose loop died (``kill -9``): every flushed sample is kept; the
    sidecar says ``status: "recovered"``. Returns ``(files, sidecar summary)``."""
    header, rows = read_raw(directory)
    ts = float(header["period"])
    summary = {"status": "recovered", "recovered": True,
               "trip": None, "duration_recorded": float(rows.shape[0] * ts)}
    return finalize(directory, summary=summary), summary
