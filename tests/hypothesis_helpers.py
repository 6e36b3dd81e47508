"""Hypothesis strategies shared by the property-based tests of the envs and the team's vec env."""

from __future__ import annotations

from hypothesis import strategies as st


def finite(low: float, high: float, width: int = 64) -> st.SearchStrategy[float]:
    """Finite floats; ``width=32`` for a float32 array's elements (hypothesis refuses ones float32 would round)."""
    return st.floats(low, high, allow_nan=False, allow_infinity=False, width=width)
