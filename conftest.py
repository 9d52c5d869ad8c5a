"""Test configuration for the whole repository (tests, doctests, notebooks).

A deterministic hypothesis profile; notebooks run at smoke scale and write to a temp dir.
"""

import os
import tempfile

from hypothesis import settings

settings.register_profile("ci", deadline=None, max_examples=100, derandomize=True)
settings.load_profile("ci")


def pytest_configure(config):
    # The notebooks nbval executes read these (their parameters cell): smoke scale, and figures
    # written outside the repository so a test run leaves the committed figures/ untouched.
    os.environ.setdefault("NWN_SCALE", "smoke")
    os.environ.setdefault("NWN_FIGURES", tempfile.mkdtemp(prefix="nwn-figures-"))
