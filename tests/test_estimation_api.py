"""maglab.estimation: explicit public API, and it stays inside its layer."""

import subprocess
import sys

import maglab.estimation as est


def test_all_resolves():
    assert est.__all__
    for symbol in est.__all__:
        assert hasattr(est, symbol), symbol
    assert len(set(est.__all__)) == len(est.__all__)


def test_imports_no_higher_layer_and_no_matplotlib():
    code = (
        "import sys, maglab.estimation; "
        "bad = [m for m in ('matplotlib', 'maglab.sim', 'maglab.control', 'maglab.cli', "
        "'maglab.experiments', 'numba') if m in sys.modules]; "
        "sys.exit(1 if bad else 0)"
    )
    # numba is loaded only when a compiled nonlinear filter is built
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
