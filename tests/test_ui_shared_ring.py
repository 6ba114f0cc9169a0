"""The loop's ring in shared memory read through /proc/PID/fd (maglab.rig.shared_ring): the
rows as written, a lapped reader's losses counted (never a row overwritten while read)."""

import numpy as np
import pytest

from maglab.rig.recorder import SampleRing
from maglab.rig.shared_ring import RingReader, telemetry_rows


def _write(ring, ks):
    for k in ks:
        row = ring.row()
        row[:] = k + np.arange(ring.data.shape[1]) * 0.5
        row[0] = k
        ring.commit()


def test_reader_sees_the_rows_the_ring_writes_and_counts_what_it_missed():
    ring = SampleRing(16, 4)
    reader = RingReader.open(ring.share())  # /proc/<this pid>/fd/<its fd>
    assert ring.shared is not None and reader.poll().shape == (0, 4)
    _write(ring, range(10))
    rows = reader.poll()
    assert rows[:, 0].tolist() == list(range(10)) and rows[3].tolist() == [3, 3.5, 4, 4.5]
    _write(ring, range(10, 50))  # 40 rows into 16 slots: the reader is lapped
    rows = reader.poll()
    # the newest capacity - 1 rows (the slot being written next is never read), the rest lost
    assert rows[:, 0].tolist() == list(range(35, 50)) and reader.dropped == 25
    assert reader.count == ring.count == 50
    _write(ring, [50, 51])
    assert reader.poll()[:, 0].tolist() == [50, 51]
    reader.close()
    ring.shared.close()


def test_the_ring_is_shared_only_before_its_first_row_and_reader_checks_the_memory():
    ring = SampleRing(8, 3)
    _write(ring, [0])
    with pytest.raises(RuntimeError, match="before the first row"):
        ring.share()
    other = SampleRing(8, 3)
    desc = other.share()
    with pytest.raises(ValueError, match="not a ring of"):
        RingReader.open({**desc, "rows": 9})
    with pytest.raises(ValueError, match="bad descriptor"):
        RingReader.open({"pid": 1})
    other.shared.close()
    with pytest.raises(OSError):  # closed: nothing to open any more
        RingReader.open(desc)


def test_telemetry_rows_keep_every_decimation_th_sample_scaled():
    rows = np.column_stack([np.arange(10.0), np.arange(10.0) * 2, np.ones(10)])
    out = telemetry_rows(rows, [0, 2], [1.0, 1e6], 3)
    assert out.tolist() == [[0, 1e6], [3, 1e6], [6, 1e6], [9, 1e6]]
    assert out.flags.c_contiguous and out.dtype == np.dtype("<f8")
