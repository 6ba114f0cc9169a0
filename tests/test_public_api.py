"""Each subpackage's __all__ is explicit and resolves."""

import importlib

import pytest

PACKAGES = ["maglab", "maglab.errors", "maglab.units", "maglab.plants", "maglab.linear",
            "maglab.experiments", "maglab.cli", "maglab.sim",
            "maglab.ident", "maglab.plants.platen", "maglab.estimation",
            "maglab.control"]


@pytest.mark.parametrize("name", PACKAGES)
def test_all_resolves(name):
    module = importlib.import_module(name)
    assert module.__all__, f"{name} has an empty __all__"
    for symbol in module.__all__:
        assert hasattr(module, symbol), f"{name}.__all__ lists missing {symbol}"
    assert len(set(module.__all__)) == len(module.__all__)


def test_core_layers_do_not_import_matplotlib():
    import subprocess
    import sys

    code = ("import sys, maglab.plants, maglab.linear; "
            "sys.exit(1 if 'matplotlib' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
