"""`posttraj check` warns of a canopy trigger (line stretch, disreef) whose condition already
holds at the run's start: the executive fires it as soon as it is armed (docs/PHYSICS.md,
Reefing), not at the crossing the deck describes.  A disreef 'altitude' falling through
1600 m on a drop from 1500 m disreefed at line stretch, and check said only OK."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from deck_helpers import DECKS, edit, line_of

from posttraj.cli import main
from posttraj.deck.load import load_deck, loads_deck
from posttraj.executive.start import trigger_start_warnings

DELAY = "name = 'full', disreef_delay = 6.0,"


@pytest.fixture(scope="module")
def drop_text() -> str:
    return (DECKS / "earth_droptest.deck").read_text()


def _disreef(text: str, kind: str, value: float, direction: str = "falling") -> str:
    return edit(
        text,
        DELAY,
        f"name = 'full', disreef = '{kind}', target = 'vehicle', value = {value}, "
        f"direction = '{direction}',",
    )


def test_a_disreef_past_its_threshold_at_the_start_is_a_located_warning(tmp_path, drop_text):
    text = _disreef(drop_text, "altitude", 1600.0)
    path = tmp_path / "drop.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    line = line_of(text, "value = 1600.0")
    col = text.split("\n")[line - 1].index("1600.0") + 1  # the value
    assert (
        f"warning: {path}:{line}:{col}: canopy 'main': the disreef to stage 'full' comes when "
        "the altitude of 'vehicle' falls through 1600 m, but it is already 1500 m at the start, "
        "below 1600 m: its crossing is over, so it fires as soon as it is armed (at line "
        "stretch)"
    ) in result.output


def test_a_trigger_armed_at_the_start_fires_at_once(drop_text):
    # line stretch at the run's start (no stretch_line): the disreef is armed at t0
    text = edit(drop_text, "stretch_line = 'riser', cds_initial", "cds_initial")
    deck = loads_deck(_disreef(text, "speed", 60.0), source="x.deck")
    ((where, warning),) = trigger_start_warnings(deck.run)
    assert where == "canopy.main.full.value"
    assert "air-relative speed of 'vehicle' falls through 60 m/s" in warning
    assert "already 53.8516 m/s at the start" in warning
    assert "so it fires at once, at the run's start" in warning


def test_a_stretch_line_taut_at_the_start_is_warned_of(drop_text):
    text = edit(drop_text, "offset_enu = 0.0, 0.0, 3.0", "offset_enu = 0.0, 0.0, 30.0")
    deck = loads_deck(text, source="x.deck")
    ((where, warning),) = trigger_start_warnings(deck.run)
    assert where == "canopy.main.stretch_line"
    assert "line 'riser' is already taut at the start" in warning
    assert deck.where(where).line == line_of(text, "stretch_line = 'riser'")


@pytest.mark.parametrize(
    ("value", "direction"),
    [(1400.0, "falling"), (1600.0, "either"), (1600.0, "rising")],
    ids=["falling-ahead", "either", "rising-ahead"],
)
def test_a_trigger_still_to_come_is_not_warned_of(drop_text, value, direction):
    deck = loads_deck(_disreef(drop_text, "altitude", value, direction), source="x.deck")
    assert trigger_start_warnings(deck.run) == []


def test_no_bundled_deck_has_a_trigger_holding_at_its_start():
    for path in sorted(DECKS.glob("*.deck")):
        assert trigger_start_warnings(load_deck(path).run) == [], path.name


CASE2 = (DECKS / "case2_equilibrium.deck").read_text()


@pytest.mark.parametrize(
    ("end", "said"),
    [
        (
            "end = 'speed', target = 'lander', value = 5.0, direction = 'falling'",
            "ends when the air-relative speed of 'lander' falls through 5 m/s, but it is "
            "already 0 m/s at the start, below it (the side it crosses to): it ends only if it "
            "first rises above 5 m/s",
        ),
        (
            "end = 'dynamic_pressure', target = 'parachute', value = 100.0, direction = 'falling'",
            "ends when the dynamic pressure of 'parachute' falls through 100 Pa, but it is "
            "already 0 Pa at the start",
        ),
        ("end = 'speed', target = 'lander', value = 5.0, direction = 'rising'", None),
        ("end = 'tension', target = 'riser_1', value = 100.0, direction = 'falling'", None),
    ],
    ids=["speed-falling", "q-falling", "speed-rising", "tension-falling"],
)
def test_a_first_phase_end_past_its_threshold_is_a_located_warning(tmp_path, end, said):
    """The first phase's end on any crossing (not only an altitude's, f66c6e4) from the side
    it crosses to: a fall from rest ending on the speed falling through 5 m/s ends only
    after the speed first rises above it; check said OK."""
    text = edit(CASE2, "end = 'time', value = 60.0", end)
    path = tmp_path / "end.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    if said is None:
        assert "warning" not in result.output, result.output
        return
    line = line_of(text, end)
    col = text.split("\n")[line - 1].index("value =") + len("value = ") + 1  # the value
    assert f"warning: {path}:{line}:{col}: phase 'descent' {said}" in result.output


def test_a_recontact_whose_bodies_start_within_its_distance_is_warned_of(tmp_path, drop_text):
    """The drop test's bag 2 m above the vehicle with a 3 m recontact distance: the event
    is the distance falling below 3 m, so the start inside it was never logged."""
    text = edit(drop_text, "offset_enu = 0.0, 0.0, 3.0", "offset_enu = 0.0, 0.0, 2.0")
    path = tmp_path / "bag.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 0, result.output
    line = line_of(text, "name = 'bag_recontact'")
    col = text.split("\n")[line - 1].index("distance = 3.0") + len("distance = ") + 1
    assert (
        f"warning: {path}:{line}:{col}: recontact 'bag_recontact': 'main' and 'vehicle' start "
        "2 m apart, within its distance 3 m"
    ) in result.output
    # the bundled deck starts the bag at the distance itself: not within it
    assert (
        "recontact"
        not in CliRunner().invoke(main, ["check", str(DECKS / "earth_droptest.deck")]).output
    )


def test_a_disreef_time_before_the_start_is_warned_of(drop_text):
    """disreef = 'time' is absolute: 5 s with the run starting at t = 10 s fired at line
    stretch without a word."""
    text = edit(drop_text, DELAY, "name = 'full', disreef = 'time', value = 5.0,")
    text = edit(text, "t_max = 600.0", "t_max = 600.0, t_start = 10.0")
    deck = loads_deck(text, source="x.deck")
    ((where, warning),) = trigger_start_warnings(deck.run)
    assert where == "canopy.main.full.value"
    assert "comes at t = 5 s (an absolute time: 15 is 5 s after the start), but the run " in warning
    assert "starts at t = 10 s, after it: its time is past" in warning
    assert (
        trigger_start_warnings(
            loads_deck(edit(text, "value = 5.0", "value = 15.0"), source="x").run
        )
        == []
    )
