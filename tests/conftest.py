"""Test-suite wide settings."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch as th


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
