"""Fixtures for the deck tests."""

from __future__ import annotations

import pytest
from deck_helpers import DECKS


@pytest.fixture
def case2_text() -> str:
    return (DECKS / "case2_equilibrium.deck").read_text()
