"""Test-suite wide settings."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import torch as th
from hypothesis import settings


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run the slow learning tests first, so that with pytest-xdist the fast tests fill the other
    worker meanwhile instead of waiting behind them at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="module")
def one_torch_thread() -> Iterator[None]:
    """One torch thread for a test module (restored afterwards): the networks are tiny and the
    2 cores are shared, so one thread is faster than two contending. Modules opt in with
    ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``."""
    before = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(before)


# Property-based tests (hypothesis): the same examples on every run (derandomize, no example
# database carried between runs), a modest number of them, and no per-example deadline, which
# would make results depend on how busy the shared cores are. HYPOTHESIS_PROFILE=thorough runs more.
settings.register_profile("ci", derandomize=True, database=None, max_examples=60, deadline=None)
settings.register_profile("thorough", derandomize=False, database=None, max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
