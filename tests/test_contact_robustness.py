"""The stops under rails of millimetres and centimetres (plain model): the skids and the
catcher belong to the track, the body is rigid with three degrees of freedom, so a
rail step may push it into a tilted pose but never through a stop, the rest pose does
not depend on how it was reached, and only a track twisted beyond what the stops allow
(|r1 + r4 - r2 - r3| > 2 (gap_land - gap_min) on the nominal geometry) is an error."""

import random
from itertools import combinations

import pytest

from maglev_cosim.errors import ModelError
from maglev_cosim.model import params
from maglev_cosim.model.plant import Plant

P = params.VEHICLE
DT = 5e-5
LAND, LOW = P["gap_land"], P["gap_min"]


def slot(plant, name):
    return [v.name for v in plant.interface.inputs].index(name)


def set_rail(plant, *rail):
    for n, r in enumerate(rail, 1):
        plant.u[slot(plant, f"rail[{n}]")] = r


def within_stops(plant):
    gaps = plant.gaps()
    return LOW - 1e-12 <= min(gaps) and max(gaps) <= LAND + 1e-12


# (rail[1], gaps in mm, contacts): the skid under magnet 1 drops away with the track,
# its catcher comes up to it at -10 mm and then pushes it down: the body pivots on the
# diagonal of skids 2 and 3 and magnet 4 lifts off, continuously
CATCHER_RAILS = [
    (-0.0099, [1.1, 11.0, 11.0, 11.0], [0, 1, 1, 1]),
    (-0.01, [1.0, 11.0, 11.0, 11.0], [-1, 1, 1, 1]),
    (-0.0101, [1.0, 11.0, 11.0, 10.9], [-1, 1, 1, 0]),
    (-0.011, [1.0, 11.0, 11.0, 10.0], [-1, 1, 1, 0]),
]


@pytest.mark.parametrize("rail, gaps, contacts", CATCHER_RAILS)
@pytest.mark.parametrize("support", [None, *combinations(range(4), 3)])
def test_a_rail_rising_under_a_resting_magnet_gives_one_rest_pose(rail, gaps, contacts,
                                                                  support):
    """Whichever three skids the body rested on (the LCP's choice, or any other), a
    skid the track took away does not hold it: once it tipped onto that skid and
    pushed the opposite magnet to its catcher ([11, 11, 11, 1] mm at -10 mm)."""
    pl = Plant()
    if support is not None:
        pl.active = tuple((n, 1) for n in support)
    set_rail(pl, rail)
    pl.step(0.0, DT)
    assert [g * 1e3 for g in pl.gaps()] == pytest.approx(gaps, abs=1e-9)
    assert pl.contacts() == contacts
    assert pl.qd == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("rail", [
    (-0.011, 0.0, 0.0, 0.0), (-0.015, 0.0, 0.0, 0.0), (0.02, 0.0, 0.0, 0.0),
    (0.019, 0.0, 0.0, 0.0), (0.0, 0.0, -0.012, 0.0), (0.012, 0.0, 0.0, 0.008),
    (0.006, -0.006, -0.004, 0.003)])
def test_rails_of_centimetres_at_rest_put_the_body_between_its_stops(rail):
    """Once a TypeError (the inverse of a singular four-stop set) escaped the step."""
    pl = Plant()
    set_rail(pl, *rail)
    for k in range(200):
        pl.step(k * DT, DT)
        assert within_stops(pl)


def test_the_twist_limit_tilts_the_body_onto_two_skids_and_two_catchers():
    pl = Plant()
    set_rail(pl, 0.02)  # r1 + r4 - r2 - r3 = 2 (gap_land - gap_min) exactly
    pl.step(0.0, DT)
    assert [g * 1e3 for g in pl.gaps()] == pytest.approx([11.0, 1.0, 1.0, 11.0], abs=1e-9)
    assert pl.contacts() == [1, -1, -1, 1]


@pytest.mark.parametrize("rail", [(0.021, 0.0, 0.0, 0.0), (0.0, -0.011, -0.011, 0.0),
                                  (0.012, 0.0, 0.0, 0.009)])
def test_a_track_twisted_beyond_the_stops_is_refused_and_changes_nothing(rail):
    pl = Plant()
    pl.step(0.0, DT)
    set_rail(pl, *rail)
    before = pl.get_state()
    with pytest.raises(ModelError) as err:
        pl.step(DT, DT)
    assert str(err.value) == (f"Plant: no pose of the vehicle keeps every magnet between its "
                              f"catcher and its skid on the rail {list(rail)} m (gap_min = "
                              f"{LOW!r} m, gap_land = {LAND!r} m)")
    assert pl.get_state() == before
    with pytest.raises(ModelError, match="no pose"):
        pl.reset()  # the same rail at the restart
    assert pl.get_state() == before


@pytest.mark.parametrize("rail, resting", [
    ({"rail[1]": 2e-4}, True), ({"rail[1]": -1e-3}, True),
    ({"rail[1]": 2e-4, "rail[3]": -1e-3}, True), ({"rail[4]": 2e-6, "rail[1]": -5e-7}, True),
    ({f"rail[{n}]": 3e-4 for n in range(1, 5)}, True),
    # skid 4 rises 20 um, the body would need skid 1 to drop 20 um, it dropped 10 um:
    # the body rests on skid 1 too (a skid dropped by more than FOLLOW is not followed
    # unless it is in the way)
    ({"rail[4]": 2e-5, "rail[1]": -1e-5}, True)])
@pytest.mark.parametrize("par", [{}, {"dx[1]": 0.01}])
def test_a_rail_given_at_the_start_gives_the_rest_pose_of_the_first_step(rail, resting,
                                                                        par):
    """reset() takes the inputs up from the body resting on its skids, as the first step
    does: once it cleared the contacts first, so that the body balanced on two diagonal
    skids and slowly tipped where the first step put it on three."""
    early, late = Plant(par), Plant(par)
    for name, value in rail.items():
        early.u[slot(early, name)] = value
    early.reset()
    for k in range(400):
        if k == 0:
            for name, value in rail.items():
                late.u[slot(late, name)] = value
        early.step(k * DT, DT)
        late.step(k * DT, DT)
        assert early.q == late.q and early.qd == late.qd
        assert (early.qd == [0.0, 0.0, 0.0]) is resting or k > 0
        assert within_stops(early)
    assert early.contacts().count(1) >= 3


def test_resting_on_the_catcher_a_rail_at_the_start_respects_every_stop():
    """z0 on the catcher, the track rising 2 mm under magnet 1: its catcher pushes it
    down; once the one-stop projection pushed magnet 4 through its own catcher."""
    pl = Plant({"z0": 1e-3})
    set_rail(pl, -2e-3)
    pl.reset()
    assert within_stops(pl)
    assert pl.gaps()[0] == pytest.approx(LOW, abs=1e-12)
    for k in range(100):
        pl.step(k * DT, DT)
        assert within_stops(pl)


def test_held_on_the_catcher_a_rail_step_tilts_the_body_between_its_stops():
    pl = Plant()
    for n in range(1, 5):
        pl.u[slot(pl, f"v[{n}]")] = 60.0
    for k in range(4000):  # up onto the catcher
        pl.step(k * DT, DT)
    assert pl.contacts() == [-1] * 4
    set_rail(pl, -2e-3)
    for k in range(4000, 4200):
        pl.step(k * DT, DT)
        assert within_stops(pl)
    assert pl.gaps()[0] == pytest.approx(LOW, abs=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_millimetre_rail_jumps_in_flight_never_pass_a_stop(seed):
    """Random rail steps of up to 4.5 mm under single magnets (at most 18 mm of twist)
    while the coils lift, hold or drop the body: every step succeeds between the stops."""
    rnd = random.Random(seed)
    par = {"z0": rnd.choice((5e-3, 1e-3, 11e-3, 8e-3))}
    if seed % 3 == 1:
        par.update({"x_cg": rnd.uniform(-0.05, 0.05), "y_cg": rnd.uniform(-0.05, 0.05)})
    if seed % 3 == 2:
        par.update({f"dx[{n}]": rnd.uniform(-0.02, 0.02) for n in range(1, 5)})
    pl = Plant(par)
    dt = rnd.choice((DT, 1e-4, 1e-3))
    for k in range(300):
        if k % 50 == 0:
            for n in range(1, 5):
                pl.u[slot(pl, f"v[{n}]")] = rnd.choice((24.3, 30.0, 60.0, 0.0, 150.0))
        if rnd.random() < 0.1:
            pl.u[slot(pl, f"rail[{rnd.randint(1, 4)}]")] = rnd.uniform(-4.5e-3, 4.5e-3)
        pl.step(k * dt, dt)
        assert within_stops(pl)
