"""Fixtures for the Monte Carlo tests: short versions of the case 3 Monte Carlo deck."""

from __future__ import annotations

import pytest
from mc_common import MC_DECK, SHORT


@pytest.fixture(scope="session")
def short_deck():
    from posttraj.deck.load import load_deck

    return load_deck(MC_DECK, overrides=SHORT)


@pytest.fixture(scope="session", autouse=True)
def warm_engine():
    """Compile (or load) the engine once in the test process, before any worker starts."""
    from posttraj.cases import paper_run
    from posttraj.executive.run import simulate

    simulate(paper_run(case=3, t_end=0.05))
