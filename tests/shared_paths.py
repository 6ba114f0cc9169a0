"""Where ``shared/`` (seeds and the rig's data) is: beside the repository, both in a developer
checkout and in CI's clean clone. Tests that need it skip with a clear reason when it is not."""

from pathlib import Path

import pytest


def _shared() -> Path | None:
    here = Path(__file__).resolve()
    for cand in (here.parents[2] / "shared", here.parents[1] / "shared"):
        if (cand / "data" / "inteco-mls").is_dir() or (cand / "seeds").is_dir():
            return cand
    return None


SHARED = _shared()
DATA = SHARED / "data" / "inteco-mls" if SHARED and (SHARED / "data" / "inteco-mls").is_dir() \
    else None
SEEDS = SHARED / "seeds" if SHARED and (SHARED / "seeds").is_dir() else None
needs_data = pytest.mark.skipif(DATA is None, reason="shared/data/inteco-mls not found beside "
                                                     "the repository")
