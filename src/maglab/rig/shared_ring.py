"""The recorder's ring buffer in shared memory, read by another process (the live page's).

A run with a control endpoint keeps its :class:`~maglab.rig.recorder.SampleRing`'s rows in
one Linux memory file (``memfd_create``; no name in ``/dev/shm``, nothing left behind after a
``kill -9``: the memory goes with the last process that maps it) instead of private memory.
The loop writes its rows there as before (no copy) and, after each row, publishes the row
count in the memory's header (one 8-byte store). A reader in another process
(:class:`RingReader`, the page's server) opens the same memory read-only through
``/proc/PID/fd/FD`` (the same user; ``subscribe`` with ``"format": "shared"`` of the control
endpoint, ``docs/rig-protocol.md``, says where) and copies the new rows at its own pace:
the loop's process does no work at all per reader or per sample read, and holds no lock.

Layout (little-endian): bytes ``0..63`` the header, int64 ``[MAGIC, rows, width, count, 0,
0, 0, 0]`` (``count``: rows written so far, all time); from byte 64, ``rows x width``
float64, row-major; row ``i`` (all-time index) is at ``i % rows``.

Consistency without a lock (a sequence counter): the reader reads ``count``, copies the rows
below it, then reads ``count`` again; a row the loop may have overwritten meanwhile (its
all-time index ``<= count - rows``) is dropped and counted in ``dropped``. The loop's stores
are seen in program order on x86-64 (the row before its count); on other CPUs the reader
takes the rows below the count it read at its previous poll (a poll later, by then long
visible).
"""

from __future__ import annotations

import mmap
import os
import platform

import numpy as np

__all__ = ["SharedRows", "RingReader", "HEADER_BYTES", "MAGIC", "telemetry_rows"]

HEADER_BYTES = 64
MAGIC = int.from_bytes(b"maglabr1", "little")
_COUNT = 3  # the header's int64 slot of the published row count
#: Stores of one thread are seen by another process in program order (no fence needed).
_ORDERED_STORES = platform.machine().lower() in ("x86_64", "amd64", "i686", "i386")


class SharedRows:
    """``rows x width`` float64 in a new memory file of this process (the writer's side).

    ``data``: the rows (a numpy view, written in place); ``published``: a one-slot int64
    memoryview, the header's ``count`` (``published[0] = n`` after row ``n - 1`` is written);
    :meth:`descriptor`: where a reader finds it. Raises ``OSError`` when the system has no
    memory files (not Linux) or no memory for them."""

    def __init__(self, rows: int, width: int) -> None:
        if not hasattr(os, "memfd_create"):
            raise OSError("shared ring: this system has no memfd_create (Linux only)")
        self.rows, self.width = int(rows), int(width)
        self.size = HEADER_BYTES + self.rows * self.width * 8
        self.fd = os.memfd_create("maglab-ring", os.MFD_CLOEXEC)
        try:
            os.ftruncate(self.fd, self.size)
            self._map = mmap.mmap(self.fd, self.size)  # MAP_SHARED, read and write
        except OSError:
            os.close(self.fd)
            raise
        words = memoryview(self._map).cast("q")
        words[0], words[1], words[2], words[_COUNT] = MAGIC, self.rows, self.width, 0
        self.published = words[_COUNT:_COUNT + 1]
        self.data = np.frombuffer(self._map, dtype="<f8", count=self.rows * self.width,
                                  offset=HEADER_BYTES).reshape(self.rows, self.width)

    def descriptor(self) -> dict:
        """What a reader needs (:meth:`RingReader.open`): ``pid``, ``fd``, ``bytes``,
        ``rows``, ``width``, ``offset`` (of the rows, bytes)."""
        return {"pid": os.getpid(), "fd": self.fd, "bytes": self.size, "rows": self.rows,
                "width": self.width, "offset": HEADER_BYTES}

    def close(self) -> None:
        """Close this process's descriptor (the rows stay mapped while ``data`` is used; a
        reader that has opened the memory keeps it)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class RingReader:
    """The rows a :class:`SharedRows` of another process has published, read at the reader's
    pace; :meth:`poll` gives those written since the previous poll (from the count at
    :meth:`open` on), ``dropped`` counts rows lost to the ring's wrap before they were read."""

    def __init__(self, mapping: mmap.mmap, rows: int, width: int, offset: int) -> None:
        self._map = mapping
        self.rows, self.width = rows, width
        self._count = np.frombuffer(mapping, dtype="<i8", count=1, offset=_COUNT * 8)
        self.data = np.frombuffer(mapping, dtype="<f8", count=rows * width,
                                  offset=offset).reshape(rows, width)
        self.cursor = int(self._count[0])
        self._seen = self.cursor  # the count read at the previous poll
        self.dropped = 0

    @classmethod
    def open(cls, descriptor: dict) -> RingReader:
        """Map the memory ``descriptor`` (``SharedRows.descriptor()``, from the control
        endpoint's ``subscribe`` reply) read-only. Raises ``OSError`` when this process may
        not open it (another user, another PID namespace, a process that is not dumpable)
        and ``ValueError`` when it is not a ring of this layout."""
        try:
            pid, fd, size = int(descriptor["pid"]), int(descriptor["fd"]), \
                int(descriptor["bytes"])
            rows, width = int(descriptor["rows"]), int(descriptor["width"])
            offset = int(descriptor.get("offset", HEADER_BYTES))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"shared ring: bad descriptor {descriptor!r} ({exc})") from None
        own = os.open(f"/proc/{pid}/fd/{fd}", os.O_RDONLY | os.O_CLOEXEC)
        try:
            if os.fstat(own).st_size < size or size != offset + rows * width * 8:
                raise ValueError(f"shared ring: /proc/{pid}/fd/{fd} is not a ring of {rows} x "
                                 f"{width} rows")
            mapping = mmap.mmap(own, size, prot=mmap.PROT_READ)
        finally:
            os.close(own)  # the mapping keeps the memory
        head = np.frombuffer(mapping, dtype="<i8", count=3)
        if head.tolist() != [MAGIC, rows, width]:
            raise ValueError(f"shared ring: /proc/{pid}/fd/{fd} has no maglab ring header")
        return cls(mapping, rows, width, offset)

    @property
    def count(self) -> int:
        """Rows the writer has published (all time)."""
        return int(self._count[0])

    def poll(self) -> np.ndarray:
        """A copy of the rows published since the last poll (``n x width``; maybe none)."""
        now = int(self._count[0])
        head = now if _ORDERED_STORES else min(now, self._seen)
        self._seen = now
        start = self.cursor
        if head - start > self.rows - 1:  # lapped: the oldest are gone already
            self.dropped += head - start - (self.rows - 1)
            start = head - (self.rows - 1)
        if head <= start:
            return self.data[:0].copy()
        a, b = start % self.rows, head % self.rows
        out = (self.data[a:b].copy() if a < b else
               np.concatenate([self.data[a:], self.data[:b]]))
        after = int(self._count[0])  # rows overwritten while they were copied: dropped
        torn = after - self.rows + 1 - start
        if torn > 0:
            self.dropped += min(torn, len(out))
            out = out[torn:]
        self.cursor = head
        return out

    def close(self) -> None:
        self.data = self._count = None
        try:
            self._map.close()
        except BufferError:  # rows still referenced by a caller: unmapped when they go
            pass


def telemetry_rows(rows: np.ndarray, pick, scale, decimation: int) -> np.ndarray:
    """The telemetry columns of the ring ``rows`` kept at ``decimation`` (every sample whose
    ``k``, column 0, is a multiple of it): ``rows[:, pick] * scale`` as contiguous
    little-endian float64 (``n x len(pick)``)."""
    kept = rows[rows[:, 0] % decimation == 0]
    return np.ascontiguousarray(kept[:, np.asarray(pick)] * np.asarray(scale), dtype="<f8")
