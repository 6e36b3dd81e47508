"""Test-suite wide settings."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run the slow learning tests first, so that with pytest-xdist the fast tests fill the other
    worker meanwhile instead of waiting behind them at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
