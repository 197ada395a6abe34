"""$canopy / $stage / $deploy / $recontact groups: parsed values, located errors."""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit, line_of

from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck, loads_deck
from posttraj.model.spec import Event

DROP = DECKS / "earth_droptest.deck"


def test_droptest_canopy_spec():
    system = load_deck(DROP).run.system
    (can,) = system.canopies
    assert can.body == "main" and can.cds_initial == 0.2
    assert can.line_stretch == Event("taut", target="riser", direction=1)
    reefed, full = can.stages
    assert (reefed.name, reefed.cds, reefed.inflation.n, reefed.inflation.fill_time) == (
        "reefed",
        40.0,
        2.0,
        0.8,
    )
    assert reefed.delay is None and reefed.event is None
    assert full.cds is None and full.delay == 6.0 and full.inflation.fill_distance == 50.0
    (dep,) = system.deployments
    assert (dep.bag, dep.vehicle, dep.speed, dep.direction_B) == (
        "main",
        "vehicle",
        35.0,
        (1.0, 0.0, 0.0),
    )
    (rc,) = system.recontacts
    assert (rc.name, rc.body_a, rc.body_b, rc.distance) == ("bag_recontact", "main", "vehicle", 3.0)


def test_disreef_event_and_table_curve_with_units():
    text = DROP.read_text()
    text = edit(
        text,
        "disreef_delay = 6.0, law = 'exponent', n = 2,\n         fill_distance = 50.0",
        "disreef = 'altitude', target = 'vehicle', value_km = 1.2, direction = 'falling',\n"
        "         law = 'table', tau = 0, 0.5, 1.0, cds_fraction = 0, 0.6, 1.0, fill_time = 2.0",
    )
    full = loads_deck(text, source="x.deck").run.system.canopies[0].stages[1]
    assert full.event == Event("altitude", 1200.0, "vehicle", -1)
    assert full.inflation.law == "table" and full.inflation.cds_fraction == (0.0, 0.6, 1.0)


@pytest.mark.parametrize(
    "old, new, marker, message",
    [
        (
            "stretch_line = 'riser'",
            "stretch_line = 'risr'",
            "$canopy",
            "stretch_line 'risr' is not a line; did you mean 'riser'?",
        ),
        (
            "$stage   canopy = 'main', name = 'reefed'",
            "$stage   canopy = 'mian', name = 'reefed'",
            "canopy = 'mian'",
            "bad.deck:52:19: $stage names canopy 'mian', which has no $canopy group; did "
            "you mean 'main'?",  # at the name (it was at the group, with no suggestion)
        ),
        (
            "disreef_delay = 6.0,",
            "disreef_delay = 6.0, disreef = 'time', value = 3.0,",
            "disreef_delay = 6.0",
            "give one of disreef_delay or disreef",
        ),
        (
            "name = 'full', disreef_delay = 6.0,",
            "name = 'full',",
            "name = 'full'",
            "needs exactly one of a disreef delay or event",
        ),
        (
            "fill_time = 0.8",
            "fill_time = 0.8, fill_distance = 9.0",
            "fill_time = 0.8",
            "give one of fill_time > 0 or fill_distance > 0",
        ),
        (
            "law = 'exponent', n = 2, fill_time",
            "law = 'exponet', n = 2, fill_time",
            "law = 'exponet'",
            "did you mean 'exponent'",
        ),
        (
            "bodies = 'main', 'vehicle'",
            "bodies = 'main', 'vehicl'",
            "bodies = 'main'",
            "'vehicl' is not a body",
        ),
        ("speed = 35.0,", "speed_km = 35.0,", "speed_km", "unit 'km' does not fit 'speed'"),
        (  # a body for a line event: the message said "does not exist"
            "disreef_delay = 6.0,",
            "disreef = 'tension', target = 'vehicle', value = 100.0,",
            "target = 'vehicle'",
            "disreef target 'vehicle' is not a line (disreef = 'tension' watches a line)",
        ),
        (  # a value a 'taut' disreef ignores (accepted silently)
            "disreef_delay = 6.0,",
            "disreef = 'taut', target = 'riser', value = 1.0,",
            "value = 1.0",
            "disreef = 'taut' takes no value",
        ),
        (  # a disreef no run reaches: the canopy stayed reefed, the run OK
            "disreef_delay = 6.0,",
            "disreef = 'speed', target = 'main', value = -5.0, direction = 'falling',",
            "value = -5.0",
            "stage 'full' would never start: its disreef speed is never below 0 m/s",
        ),
        (  # the bag's velocity was set from its own (accepted silently)
            "$deploy  bag = 'main', vehicle = 'vehicle'",
            "$deploy  bag = 'main', vehicle = 'main'",
            "$deploy  bag = 'main', vehicle = 'main'",
            "the bag 'main' cannot be its own deployment vehicle",
        ),
        (  # a second $deploy of one bag replaced the first silently
            "$recontact  name",
            "$deploy  bag = 'main', vehicle = 'vehicle', speed = 5.0  $end\n$recontact  name",
            "speed = 5.0",
            "bag 'main' has a $deploy group already: one per bag",
        ),
        (  # a curve past tau = 1: its tail was never read, the drag area jumped to cds
            "law = 'exponent', n = 2, fill_time",
            "law = 'table', tau = 0, 0.5, 1.0, 1.5, cds_fraction = 0, 0.6, 1.3, 1.0, fill_time",
            "tau = 0, 0.5",
            "the curve goes on to tau = 1.5, but a fill ends at tau = 1",
        ),
        (  # a curve ending at 1.3: the drag area jumped from 1.3 to 1 x cds at tau = 1
            "law = 'exponent', n = 2, fill_time",
            "law = 'table', tau = 0, 0.5, 0.8, cds_fraction = 0, 0.6, 1.3, fill_time",
            "cds_fraction = 0, 0.6",
            "the curve is 1.3 at tau = 1 (the end of the fill)",
        ),
        (  # an exponent the table law ignores (it was accepted silently)
            "law = 'exponent', n = 2, fill_time",
            "law = 'table', tau = 0, 1, cds_fraction = 0, 1, n = 2, fill_time",
            "law = 'table'",
            "'n' does not apply to law = 'table'",
        ),
        (  # a name no value path can hold ('main.canopy.a.b.cds'); '$' broke the plots
            "name = 'reefed', cds = 40.0,",
            "name = 'ree.f$d', cds = 40.0,",
            "name = 'ree.f$d'",
            "stage name 'ree.f$d' must be letters, digits and _",
        ),
        (
            "name = 'bag_recontact'",
            "name = 'bag recontact'",
            "name = 'bag recontact'",
            "recontact name 'bag recontact' must be letters, digits and _",
        ),
        (  # the reefing ratio as a key: "did you mean 'cds_fraction'" (the curve's)
            "name = 'reefed', cds = 40.0,",
            "name = 'reefed', cds_ratio = 0.1,",
            "cds_ratio = 0.1",
            "$stage takes the stage's drag area, not its reefing ratio: give cds = ratio * "
            "cd * sref (the full canopy's drag area; here cd * sref = 390.242 m^2)",
        ),
        (  # a disreef at line stretch: the reefed stage lasted no time, said OK
            "name = 'full', disreef_delay = 6.0,",
            "name = 'full', disreef_delay = 0.0,",
            "disreef_delay = 0.0",
            "stage 'full' of canopy 'main' disreefs 0.0 s after line stretch, but the stage "
            "ahead of it, 'reefed', starts at line stretch: 'reefed' would last no time",
        ),
        (  # a bag with more drag area than the open canopy (fill fraction 1.28 at t = 0)
            "cds_initial = 0.2",
            "cds_initial = 500.0",
            "cds_initial = 500.0",
            "cds_initial of canopy 'main' (500.0 m^2, the bag's drag area before line "
            "stretch) is more than the full canopy's (390.242 m^2)",
        ),
        (  # a reefing ratio above 1 (400 / 390.24): the canopy shrank at its disreef
            "name = 'reefed', cds = 40.0,",
            "name = 'reefed', cds = 400.0,",
            "cds = 400.0",
            "reefed stage 'reefed' of canopy 'main' has a drag area of 400.0 m^2, more than "
            "the full canopy's (cd * sref = 390.242 m^2): a reefing ratio of 1.02501 > 1",
        ),
        (  # the full stage given a drag area below the reefed one's (40 > 30)
            "name = 'full', disreef_delay = 6.0,",
            "name = 'full', cds = 30.0, disreef_delay = 6.0,",
            "name = 'reefed', cds = 40.0",
            "more than the full canopy's (the last stage 'full''s cds = 30.0 m^2): a "
            "reefing ratio of 1.33333 > 1",
        ),
        (
            "$phase  name = 'deployment', end = 'phase_time', value = 15.0",
            "$phase  name = 'deployment', end = 'phase_time', value = 15.0,\n"
            "        fill = 'main', fill_time = 2.0",
            "fill = 'main'",
            "fill names 'main', which has a canopy model",
        ),
    ],
)
def test_located_errors(old, new, marker, message):
    text = edit(DROP.read_text(), old, new)
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    got = str(exc.value)
    assert message in got, got
    assert f"bad.deck:{line_of(text, marker)}:" in got, got


def test_phase_fill_of_a_canopy_body_is_refused_in_the_api():
    """A phase fill would multiply the stages' drag area: refused, not combined."""
    import dataclasses as dc

    from posttraj.executive.run import simulate

    run = load_deck(DROP).run
    ph = dc.replace(run.phases[0], fill=("main",), fill_time=2.0)
    with pytest.raises(ValueError, match="fill of main, which has a canopy model"):
        simulate(dc.replace(run, phases=(ph, *run.phases[1:])))


def test_a_stretch_time_before_the_start_is_a_located_error():
    """stretch_time is absolute (as a phase's end = 'time'): one before t_start used to
    fire silently at the run's start."""
    text = edit(DROP.read_text(), "integrator = 'rk4'", "integrator = 'rk4', t_start = 100.0")
    text = edit(text, "stretch_line = 'riser'", "stretch_time = 2.0")
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    got = str(exc.value)
    assert "stretch_time = 2.0 s of canopy 'main' is before the run starts" in got, got
    assert f"bad.deck:{line_of(text, 'stretch_time = 2.0')}:" in got, got
    ok = edit(text, "stretch_time = 2.0", "stretch_time = 102.0")
    assert loads_deck(ok, source="ok.deck").run.system.canopies[0].line_stretch.value == 102.0


def test_disreef_timers_out_of_order_are_refused():
    """The cluster's full stage at 5 s after line stretch, behind reef_2 at 10 s: reef_2
    was skipped (both disreefs at 10.05 s), the snatch 162 kN, and check said OK."""
    text = (DECKS / "cluster_3mains.deck").read_text()
    bad = text.replace(
        "$stage  canopy = 'main_1', name = 'full', disreef_delay = 16.0",
        "$stage  canopy = 'main_1', name = 'full', disreef_delay = 5.0",
    )
    with pytest.raises(DeckError) as exc:
        loads_deck(bad, source="bad.deck")
    got = str(exc.value)
    assert "'reef_2', starts 10.0 s after line stretch: 'reef_2' would last no time" in got
    assert f"bad.deck:{line_of(bad, 'disreef_delay = 5.0')}:" in got


def test_a_broken_stage_does_not_also_say_the_canopy_has_none(tmp_path):
    """A canopy's only $stage with a problem (its CSV curve's column misspelt) was also
    reported as "canopy 'main' has no $stage groups"."""
    (tmp_path / "curve.csv").write_text("tau,cds_fractio\n0,0\n0.5,0.3\n1,1\n")
    text = DROP.read_text()
    start = text.index("$stage   canopy = 'main', name = 'full'")
    end = text.index("$end", start) + len("$end")
    text = text[:start] + text[end:]
    text = edit(
        text,
        "law = 'exponent', n = 2, fill_time",
        "law = 'table', curve_file = 'curve.csv', fill_time",
    )
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck", base_dir=tmp_path)
    got = str(exc.value)
    assert "unknown column 'cds_fractio'" in got and "has no $stage groups" not in got, got
