"""Control beyond the paper: the two-degree-of-freedom structure, the supervisor's landing
and its coil-fault handling (plain closed loop and the FMUs)."""

import math

import numpy as np
import pytest

from maglev_cosim.ems import cli
from maglev_cosim.ems import scenario as sc
from maglev_cosim.ems.closed_loop import simulate
from maglev_cosim.model import magnet, params
from maglev_cosim.model.controller import (
    FAULT_HOLD,
    FAULT_LANDING,
    LEVITATING,
    LIFTING,
    PARKED,
    Controller,
)

P = params.VEHICLE
GAPS = [f"Plant.gap[{n}]" for n in range(1, 5)]
CURRENTS = [f"Plant.i[{n}]" for n in range(1, 5)]


def lift(structure, plant=None, every=4):
    r = simulate(1.5, parameters={"Controller": {"structure": structure},
                                  "Plant": plant or {}}, record_every=every)
    return {k: np.asarray(v) for k, v in r.items()}


def tracking(r):
    t = r["time"]
    gap = np.mean([r[g] for g in GAPS], axis=0)
    off = np.nonzero(r["Plant.contact[1]"] == 0)[0]
    k0 = off[0]
    err = np.abs(gap[k0:] - r["Controller.z_ref"][k0:]).max()
    outside = np.nonzero(np.abs(gap - 5e-3) > 0.12e-3)[0]
    settle = t[outside[-1] + 1]
    return t[k0], err, max(0.0, 5e-3 - gap.min()), settle, max(r[i].max() for i in CURRENTS)


@pytest.fixture(scope="module")
def paper():
    return lift(0)


@pytest.fixture(scope="module")
def two_dof():
    return lift(1)


@pytest.mark.slow
def test_the_papers_lift_is_unchanged_by_the_supervisor(paper):
    alone = simulate(1.5, parameters={"Controller": {"supervisor": 0}}, record_every=4)
    for key in alone:
        if key not in ("Controller.mode",):
            assert np.array_equal(np.asarray(alone[key]), paper[key]), key
    # the paper's weakness, reproduced: the vehicle overtakes its own reference by 2 mm
    assert tracking(paper)[1] > 2e-3
    assert set(np.unique(paper["Controller.mode"])) == {PARKED, LIFTING, LEVITATING}


@pytest.mark.slow
def test_two_degree_of_freedom_lift_tracks_its_reference(two_dof):
    liftoff, err, overshoot, settle, peak = tracking(two_dof)
    assert err <= 0.2e-3  # the paper's controller: 2.18 mm
    assert overshoot == 0.0
    assert settle <= 0.6
    assert peak <= 13.5
    assert liftoff < 0.05  # the lift-off margin pulls it off the skids at once
    assert np.mean([two_dof[i][-1] for i in CURRENTS]) == pytest.approx(
        magnet.equilibrium_current(P, 5e-3), rel=1e-3)


@pytest.mark.slow
def test_two_degree_of_freedom_with_a_heavier_vehicle_than_its_model():
    r = lift(1, plant={"M": 250.0})  # the feedforward still for 200 kg
    _, err, overshoot, settle, _ = tracking(r)
    assert overshoot == 0.0
    assert settle <= 0.7
    assert r["Plant.gap[1]"][-1] == pytest.approx(5e-3, abs=1e-6)


def test_an_open_coil_is_detected_within_its_detection_time():
    c = Controller()
    c.u[0:4] = [5e-3] * 4
    c.u[4] = 5e-3
    c.reset()
    ts = c.p["Ts"]
    cur_slots = [v.name for v in c.interface.inputs].index("i[1]")
    k = 0
    for _ in range(50):  # levitating, the coils follow their references
        c.step(k * ts, ts)
        for n in range(4):
            c.u[cur_slots + n] = c.outputs()[n] * 0.99
        k += 1
    assert c.mode in (LIFTING, LEVITATING) and not any(c._dead)
    c.u[cur_slots + 3] = 0.0  # coil 4 carries nothing any more
    n_detect = None
    for j in range(100):
        c.step(k * ts, ts)
        k += 1
        if c._dead[3]:
            n_detect = j + 1
            break
    assert n_detect is not None
    assert n_detect * ts == pytest.approx(c.p["fault_time"], abs=1.01 * ts)
    assert c.mode in (FAULT_LANDING, FAULT_HOLD)
    c.step(k * ts, ts)
    assert c.outputs()[3] == 0.0  # the dead coil's reference


def test_parked_controller_commands_nothing_and_lifts_on_command():
    c = Controller()
    c.u[0:4] = [P["gap_land"]] * 4
    c.u[4] = P["gap_land"]  # commanded to sit where it is
    c.reset()
    ts = c.p["Ts"]
    for k in range(10):
        c.step(k * ts, ts)
    assert c.mode == PARKED and c.outputs()[:4] == [0.0] * 4
    c.u[4] = 5e-3
    c.step(10 * ts, ts)
    c.step(11 * ts, ts)
    assert c.mode == LIFTING and min(c.outputs()[:4]) > 0.0


class Runs:
    def __init__(self, ssp):
        self.ssp, self.cache = ssp, {}

    def __call__(self, name, engine="internal", **overrides):
        key = (name, engine, tuple(sorted(overrides.items())))
        if key not in self.cache:
            self.cache[key] = sc.run(sc.find(name), ssp=self.ssp, engine=engine,
                                     overrides=overrides)
        return self.cache[key]


@pytest.fixture(scope="module")
def runs(native_ssp):
    # the control behaviour on the native twins: the Python FMUs give the same results bit
    # for bit over these scenarios (test_scenarios), and libcosim runs the twins 15x faster
    return Runs(native_ssp)


def onsets(d, n):
    c = d[f"Plant.contact[{n}]"]
    return np.nonzero((c[1:] == 1) & (c[:-1] != 1))[0] + 1


@pytest.mark.slow
def test_land_touches_down_softly_and_switches_the_currents_off(runs):
    d = runs("land").result.data
    t = d["time"]
    after = t >= 1.5
    assert min(d[g][after].min() for g in GAPS) >= 4e-3
    for n in range(1, 5):
        k = onsets(d, n)
        assert len(k) >= 1
        g = d[f"Plant.gap[{n}]"]
        speed = (g[k[0] - 1] - g[k[0] - 2]) / (t[k[0] - 1] - t[k[0] - 2])
        assert speed <= 0.020
    assert max(d[i][-1] for i in CURRENTS) == pytest.approx(0.0, abs=1e-9)
    assert d["Controller.mode"][-1] == PARKED


@pytest.mark.slow
def test_coil_fault_lands_without_touching_the_catcher(runs):
    o = runs("coil-fault")
    d = o.result.data
    t = d["time"]
    after = t >= 1.5
    assert min(d[g][after].min() for g in GAPS) >= 2e-3
    assert all(d[f"Plant.contact[{n}]"][after].min() >= 0 for n in range(1, 5))
    assert o.metrics["on_the_skids_after"]["value"] <= 1.0
    detected = t[np.argmax(d["Controller.fault[4]"] > 0)]
    assert 1.5 < detected <= 1.5 + 0.015  # 5 ms below 30 % of its reference, after decay
    assert np.all(d["Controller.i_ref[4]"][t > detected + 2e-4] == 0.0)
    assert o.metrics["touchdown_speed"]["value"] > 0  # reported
    assert o.passed


def three_magnet_statics(m, x, y, dead=3, gap=5e-3):
    k, g = magnet.force_constant(P), P["g"]
    xs, ys = (-P["a"], -P["a"], P["a"], P["a"]), (P["b"], -P["b"], P["b"], -P["b"])
    live = [n for n in range(4) if n != dead]

    # the three forces carry the weight and its moments: linear in the forces
    a = np.array([[1.0] * 3, [ys[n] for n in live], [xs[n] for n in live]])
    f = np.linalg.solve(a, [(P["M"] + m) * g, m * g * y, m * g * x])
    out = [0.0] * 4
    for n, fn in zip(live, f, strict=True):
        out[n] = gap * math.sqrt(fn / k)
    return out


@pytest.mark.slow
def test_coil_fault_offcentre_keeps_levitating_on_three_magnets(runs):
    o = runs("coil-fault-offcentre")
    d = o.result.data
    assert d["Controller.mode"][-1] == FAULT_HOLD
    assert [d[g][-1] for g in GAPS] == pytest.approx([5e-3] * 4, abs=1e-7)
    want = three_magnet_statics(40.0, -0.45, -0.15)
    got = [d[i][-1] for i in CURRENTS]
    assert got[3] == pytest.approx(0.0, abs=1e-9)
    assert got[:3] == pytest.approx(want[:3], rel=1e-2)
    assert o.metrics["gap_error_peak"]["value"] > 0  # reported
    assert o.passed


@pytest.mark.slow
@pytest.mark.engines
@pytest.mark.parametrize("name, structure", [("lift", 1), ("coil-fault-offcentre", 0)])
def test_two_dof_and_supervisor_run_alike_in_libcosim(runs, name, structure):
    pytest.importorskip("libcosimpy")
    over = {"Controller.structure": structure}
    a = runs(name, **over).result.data
    b = runs(name, "libcosim", **over).result.data
    ta = {round(t / 5e-5): k for k, t in enumerate(a["time"])}
    pairs = [(ta[round(t / 5e-5)], k) for k, t in enumerate(b["time"]) if round(t / 5e-5) in ta]
    ia, ib = (np.array(x) for x in zip(*pairs, strict=True))
    assert max(np.abs(a[g][ia] - b[g][ib]).max() for g in GAPS) < 1e-9
    assert np.array_equal(a["Controller.mode"][ia], b["Controller.mode"][ib])


@pytest.mark.slow
def test_compare_writes_one_table_with_both_controllers(native_ssp, tmp_path):
    rc = cli.main(["compare", "--scenarios", "lift", "--ssp", str(native_ssp),
                   "--out", str(tmp_path)])
    assert rc == 0
    text = (tmp_path / "compare.md").read_text()
    assert "| scenario | metric | paper | 2dof |" in text
    row = next(line for line in text.splitlines() if line.startswith("| lift | settling_time"))
    paper_s, two_dof_s = (float(c.split()[0]) for c in row.split("|")[3:5])
    assert paper_s != two_dof_s  # two runs, not one number twice
    assert (tmp_path / "lift.png").stat().st_size > 10_000
