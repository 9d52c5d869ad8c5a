"""Test configuration for the whole repository (tests, doctests, notebooks).

A deterministic hypothesis profile; notebooks run at smoke scale and write to a temp dir.
"""

import os
import shutil
import tempfile

import pytest
from hypothesis import settings

settings.register_profile("ci", deadline=None, max_examples=100, derandomize=True)
settings.load_profile("ci")


_made: list[str] = []   # the figures folder this process made (removed when the run ends)


def pytest_configure(config):
    # The notebooks nbval executes read these (their parameters cell): smoke scale, and figures
    # written outside the repository so a test run leaves the committed figures/ untouched.
    # xdist's workers inherit the controller's folder.
    os.environ.setdefault("NWN_SCALE", "smoke")
    if "NWN_FIGURES" not in os.environ:
        _made.append(tempfile.mkdtemp(prefix="nwn-figures-"))
        os.environ["NWN_FIGURES"] = _made[-1]


def pytest_unconfigure(config):
    while _made:
        shutil.rmtree(_made.pop(), ignore_errors=True)
        os.environ.pop("NWN_FIGURES", None)


@pytest.fixture
def torch_state():
    """One thread while a test runs, and torch's thread count and deterministic mode put back
    afterwards (``fit`` and the benchmarks set both process-wide). Modules that fit use it with
    ``pytestmark = pytest.mark.usefixtures("torch_state")``."""
    import torch

    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(det)
