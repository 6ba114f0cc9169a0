"""Interrupted ``maglab`` processes leave every output complete or absent (issue 13).

Real processes (``python -m maglab``) writing outputs (``simulate --out``, ``compare --out``)
get SIGINT or SIGKILL at a seeded random point of their writing phase (the signal follows the
first temporary file by a random 0-40 ms; before it, nothing has been written). Afterwards
every file under its final name loads completely (npz, csv, mat, png, html) and, after SIGINT,
no temporary file remains (after SIGKILL a hidden ``.NAME.*.tmp.EXT`` may: the process had no
chance to remove it, and it never carries a final name). The one end-to-end test of the
atomic writers: three short runs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import maglab

SRC = str(Path(maglab.__file__).resolve().parents[1])


def _spawn(args, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    # SIGINT at its default in the child, whatever the launcher left: a shell runs a
    # background job (`make test &`) with SIGINT ignored, and Python then keeps it ignored
    return subprocess.Popen([sys.executable, "-m", "maglab", *args], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.glob(".*") if ".tmp" in p.name] if folder.is_dir() else []


def _wait_for_writing(proc: subprocess.Popen, folder: Path, timeout: float = 120.0) -> bool:
    """Poll until the first temporary output file appears (True) or the process ends."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _temporaries(folder):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    proc.kill()
    pytest.fail("the process neither wrote nor ended")


def _loads(path: Path) -> None:
    """Read ``path`` completely by its kind (raises when it is truncated or corrupt)."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path) as data:
            assert data.files and all(data[k].size >= 0 for k in data.files)
    elif suffix == ".csv":
        arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        assert arr.shape[0] > 0
    elif suffix == ".mat":
        from scipy.io import loadmat

        assert loadmat(path)
    elif suffix == ".png":
        import matplotlib.image

        assert matplotlib.image.imread(path).size > 0
    elif suffix == ".html":
        assert path.read_text().rstrip().endswith("</html>")
    else:
        pytest.fail(f"unexpected output {path.name}")


TRIALS = [
    ("simulate", signal.SIGINT, ["simulate", "--duration", "1s", "--noise", "off"]),
    ("simulate", signal.SIGKILL, ["simulate", "--duration", "1s", "--noise", "off"]),
    ("compare", signal.SIGINT, ["compare", "--controllers", "lqi", "--estimators", "kf",
                                "--references", "stairs", "--duration", "0.5s",
                                "--noise", "off"]),
]


@pytest.mark.parametrize(("name", "sig", "args"), TRIALS,
                         ids=[f"{n}-{s.name}" for n, s, _ in TRIALS])
def test_interrupted_outputs_are_complete_or_absent(name, sig, args, tmp_path):
    rng = np.random.default_rng([13, int(sig), len(name)])
    out = tmp_path / "out"
    proc = _spawn([*args, "--out", str(out)], tmp_path)
    assert _wait_for_writing(proc, out), "the run ended before writing its outputs"
    time.sleep(float(rng.uniform(0.0, 0.04)))
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    # the signal landed while the outputs were being written (four files, a figure last)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, (proc.returncode, err)
        assert err.strip().splitlines()[-1] == "maglab: interrupted", err
    else:
        assert proc.returncode == -signal.SIGKILL, proc.returncode
    finals = [p for p in out.iterdir() if not p.name.startswith(".")] if out.is_dir() else []
    for path in finals:
        _loads(path)
    if sig != signal.SIGKILL:
        assert _temporaries(out) == [], _temporaries(out)
    else:
        assert all(p.name.startswith(".") for p in _temporaries(out))


def test_parallel_runs_into_one_folder_leave_complete_files(tmp_path):
    """Three ``simulate --out par`` at once (the issue's 6-in-40 corrupt case): seeds 1 and 2
    write under their own names, a second seed-1 run replaces the first with ``--force``;
    every file loads and no temporary remains."""
    out = tmp_path / "par"
    # the Python engine: three cold processes compile less at once (a fresh cache on CI)
    base = ["simulate", "--duration", "0.5s", "--noise", "on", "--engine", "python",
            "--out", str(out)]
    procs = [_spawn([*base, "--seed", "1"], tmp_path), _spawn([*base, "--seed", "2"], tmp_path),
             _spawn([*base, "--seed", "1", "--force"], tmp_path)]
    results = [(p.returncode, err) for p in procs for _, err in [p.communicate(timeout=400)]]
    # the two seed-1 runs race: both succeed (--force), or the one without it finds the other's
    # file and refuses it in one line (exit 2) before running
    assert results[1][0] == 0 and results[2][0] == 0, results
    assert results[0][0] in (0, 2), results
    assert all("Traceback" not in err for _, err in results)
    finals = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert {n.split("-s")[-1].split(".")[0] for n in finals} == {"1", "2"}, finals
    assert len(finals) == 8, finals  # npz, csv, mat, png per seed
    for name in finals:
        _loads(out / name)
    assert _temporaries(out) == []
