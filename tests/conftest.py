"""Test-session set-up shared by every test module."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_the_test_temp_dir(tmp_path_factory):
    """SB3 models made without a logger write an (empty) ``SB3-<time>`` folder per ``learn`` in the
    system temp directory; point them at 0.1.0.dev7's temporary folder (workers inherit it)."""
    before = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))
    yield
    if before is None:
        os.environ.pop("SB3_LOGDIR", None)
    else:
        os.environ["SB3_LOGDIR"] = before
