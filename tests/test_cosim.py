"""Co-simulation of the built SSP: the internal orchestrator, libcosim and ecos."""

import shutil
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from maglev_cosim.cosim.engines import run_engine
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.ems import lift as scenarios
from maglev_cosim.ems.closed_loop import simulate
from maglev_cosim.errors import CosimError, SettingsError
from maglev_cosim.model import params

P = params.VEHICLE
REC = scenarios.LIFT_RECORD
EXPECTED_STEPS = {"Plant": 30000, "Controller": 7500, "CurrentLoop": 30000}


_MODULES = {"libcosim": "libcosimpy", "ecos": "ecospy"}


class Runs:
    """Every engine and mode on the same .ssp, recording the same variables every 2e-4 s,
    each run once, when first asked for."""

    def __init__(self, system_ssp):
        self.ssp, self.cache = system_ssp, {}

    def __getitem__(self, key):
        engine, mode = key
        if engine in _MODULES:
            pytest.importorskip(_MODULES[engine], reason=f"{engine}: pip install -e '.[engines]'")
        if key not in self.cache:
            self.cache[key] = run_engine(engine, self.ssp, record=REC, output_interval=2e-4,
                                         mode=mode)
        return self.cache[key]


@pytest.fixture(scope="module")
def runs(system_ssp):
    return Runs(system_ssp)


def on_common_times(a, b):
    ta = {round(t / 5e-5): k for k, t in enumerate(a["time"])}
    pairs = [(ta[round(t / 5e-5)], k) for k, t in enumerate(b["time"]) if round(t / 5e-5) in ta]
    assert len(pairs) >= len(b["time"]) - 1
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def max_gap_difference(a, b):
    ia, ib = on_common_times(a, b)
    return max(np.abs(a[g][ia] - b[g][ib]).max() for g in scenarios.GAPS)


@pytest.mark.slow
def test_internal_lift_meets_the_reference(runs):
    r = runs[("internal", "default")]
    m = scenarios.lift_metrics(r.data, 5e-3)
    assert m.start == P["gap_land"]
    assert m.overshoot <= 0.05e-3
    t, z = r["time"], r["Plant.z"]
    assert np.abs(z[t >= 1.0] - 5e-3).max() <= 0.12e-3
    for i in m.final_currents:
        assert i == pytest.approx(5.52, rel=5e-3)
    assert abs(m.final_alpha) < 1e-5 and abs(m.final_beta) < 1e-5
    assert m.min_gap > P["gap_min"]
    for n in range(1, 5):
        assert (r[f"Plant.contact[{n}]"] != -1).all()  # the catcher is never touched
    assert r.steps == EXPECTED_STEPS


@pytest.mark.slow
def test_internal_agrees_with_the_plain_closed_loop(runs):
    r = runs[("internal", "default")]
    plain = simulate(1.5, record_every=4)
    assert np.allclose(plain["time"], r["time"], rtol=0, atol=1e-12)
    for name in scenarios.GAPS + ["Plant.z"]:
        assert np.abs(np.asarray(plain[name]) - r[name]).max() <= 1e-9


@pytest.mark.slow
@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_compatibility_mode_reproduces_the_engine(runs, engine):
    theirs, ours = runs[(engine, "default")], runs[("internal", engine)]
    assert max_gap_difference(ours, theirs) <= 1e-9
    assert theirs.steps == EXPECTED_STEPS


@pytest.mark.slow
@pytest.mark.engines
def test_default_mode_and_engines_agree_within_20_um(runs):
    keys = [("internal", "default"), ("libcosim", "default"), ("ecos", "default")]
    for a in keys:
        for b in keys:
            assert max_gap_difference(runs[a], runs[b]) <= 20e-6


@pytest.mark.slow
def test_modes_differ_where_the_transfer_rule_differs(runs):
    """The ecos rule hands a slow block's output over one base step early."""
    assert max_gap_difference(runs[("internal", "default")], runs[("internal", "ecos")]) > 1e-7


def test_csv_has_time_first_then_component_variables(runs, tmp_path):
    r = runs[("internal", "default")]
    path = r.to_csv(tmp_path / "lift.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["time"] + REC
    back = np.genfromtxt(path, delimiter=",", names=True)
    assert np.array_equal(back["Plantz"], r["Plant.z"])


def test_overrides_and_step_sizes_apply(system_ssp):
    sim = Simulation(system_ssp, parameters={"Plant.z0": 5e-3, "Controller.z_cmd": 6e-3},
                     step_sizes={"Controller": 4e-4})
    r = sim.run(stop_time=0.05, record=["Plant.z", "Controller.z_ref"], output_interval=4e-4)
    assert r["Plant.z"][0] == 5e-3
    assert r.steps == {"Plant": 1000, "Controller": 125, "CurrentLoop": 1000}


def test_bad_override_names_component_variable_and_value(system_ssp):
    with pytest.raises(CosimError, match=r"override Plant.mass = 3.0: component Plant has no"):
        Simulation(system_ssp, parameters={"Plant.mass": 3.0})
    sim = Simulation(system_ssp, parameters={"Plant.M": -200.0})
    with pytest.raises(CosimError, match=r"Plant.*M = -200.0"):
        sim.run(stop_time=0.01)


def _fmu_variant(src, dest, edit):
    """A copy of an FMU whose modelDescription.xml has been edited by `edit(root)`."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                edit(root)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            zout.writestr(item, data)
    return dest


@pytest.mark.slow
def test_replacing_the_controller_by_a_copy_is_bit_identical(system_ssp, fmu_dir, tmp_path, runs):
    copy = shutil.copy(fmu_dir / "Controller.fmu", tmp_path / "MyController.fmu")
    r = run_engine("internal", system_ssp, record=REC, output_interval=2e-4,
                   replace={"Controller": copy})
    ref = runs[("internal", "default")]
    for name in REC:
        assert np.array_equal(r[name], ref[name]), name


def test_replacement_with_mismatched_ports_names_every_port(system_ssp, fmu_dir, tmp_path):
    def edit(root):
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") == "gap[3]":
                sv.set("name", "gap3")
            if sv.get("name") == "z_cmd":
                sv.set("causality", "parameter")
                sv.set("variability", "tunable")
        mv = root.find("ModelVariables")
        for sv in list(mv):
            if sv.get("name") == "i_alpha":
                mv.remove(sv)
        ms = root.find("ModelStructure")  # its indices would be off by one now
        for child in list(ms):
            ms.remove(child)

    bad = _fmu_variant(fmu_dir / "Controller.fmu", tmp_path / "Bad.fmu", edit)
    with pytest.raises(CosimError) as err:
        Simulation(system_ssp, replace={"Controller": bad})
    msg = str(err.value)
    assert "no variable 'gap[3]'" in msg  # a connected port: required
    assert "z_cmd is a parameter, the connector an input" in msg
    assert "i_alpha" not in msg  # only recorded: a note, not a problem ...
    with pytest.raises(CosimError, match="no variable 'i_alpha'"):  # ... unless strict
        Simulation(system_ssp, replace={"Controller": bad}, strict=True)


def test_a_replacement_without_the_unconnected_ports_runs_with_notes(system_ssp, fmu_dir,
                                                                     tmp_path):
    def edit(root):
        mv = root.find("ModelVariables")
        for sv in list(mv):
            if sv.get("name") in ("i_alpha", "z_est"):
                mv.remove(sv)
        ms = root.find("ModelStructure")
        for child in list(ms):
            ms.remove(child)

    lean = _fmu_variant(fmu_dir / "Controller.fmu", tmp_path / "Lean.fmu", edit)
    sim = Simulation(system_ssp, replace={"Controller": lean})
    assert any("no variable 'i_alpha'" in n for n in sim.notes)
    assert "Controller.i_alpha" not in sim.outputs()


def _unit_variant(fmu_dir, tmp_path, name, unit, base):
    def edit(root):
        units = root.find("UnitDefinitions")
        if units is None:  # FMI order: right after the CoSimulation element
            units = ET.Element("UnitDefinitions")
            root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        u = ET.SubElement(units, "Unit", name=unit)
        ET.SubElement(u, "BaseUnit", base)
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") == "i_ref[2]":
                sv[0].set("unit", unit)

    return _fmu_variant(fmu_dir / "Controller.fmu", tmp_path / name, edit)


def test_replacement_with_a_unit_of_another_dimension_is_reported(system_ssp, fmu_dir,
                                                                  tmp_path):
    bad = _unit_variant(fmu_dir, tmp_path, "Bad.fmu", "V",
                        {"kg": "1", "m": "2", "s": "-3", "A": "-1"})
    with pytest.raises(CosimError, match=r"i_ref\[2\] has unit 'V'.*'A'"):
        Simulation(system_ssp, replace={"Controller": bad})


def test_replacement_with_a_convertible_unit_is_accepted(system_ssp, fmu_dir, tmp_path):
    ok = _unit_variant(fmu_dir, tmp_path, "MilliAmps.fmu", "mA", {"A": "1", "factor": "0.001"})
    Simulation(system_ssp, replace={"Controller": ok})  # converted on the connection


def test_missing_replacement_fmu(system_ssp, tmp_path):
    with pytest.raises(CosimError, match=r"component CurrentLoop: FMU not found"):
        Simulation(system_ssp, replace={"CurrentLoop": tmp_path / "nope.fmu"})


def test_unknown_component_and_mode(system_ssp):
    with pytest.raises(SettingsError, match="'Plnat': no such component"):
        Simulation(system_ssp, step_sizes={"Plnat": 1e-4})
    with pytest.raises(SettingsError, match="no component 'Plnat'"):
        Simulation(system_ssp, replace={"Plnat": "x.fmu"})
    with pytest.raises(SettingsError, match="transfer mode 'gauss'"):
        Simulation(system_ssp, mode="gauss")


def test_a_failing_run_frees_every_fmu(system_ssp):
    sim = Simulation(system_ssp, parameters={"CurrentLoop.Kp": -1.0})
    with pytest.raises(CosimError, match=r"CurrentLoop.*Kp = -1.0"):
        sim.run(stop_time=0.01)
    assert all(c.inst is None for c in sim.comps.values())
    # and the process can go on with new instances of the same FMUs
    r = Simulation(system_ssp).run(stop_time=0.01, record=["Plant.z"])
    assert r["Plant.z"][-1] == P["gap_land"]


def test_progress_is_reported(system_ssp):
    seen = []
    Simulation(system_ssp).run(stop_time=0.02, record=["Plant.z"],
                               progress=lambda t, stop: seen.append((t, stop)))
    assert len(seen) == 20 and seen[-1] == pytest.approx((0.02, 0.02))


@pytest.mark.slow
def test_component_order_in_the_ssp_does_not_matter(system_ssp, ssp_folder):
    import re

    path = ssp_folder / "SystemStructure.ssd"
    text = path.read_text()
    comps = re.findall(r"\s*<ssd:Component .*?</ssd:Component>", text, flags=re.S)
    reordered = text.replace("".join(comps), "".join(reversed(comps)))
    assert reordered != text
    path.write_text(reordered)
    rec = ["Plant.z", "Controller.i_ref[1]", "Controller.gap[1]"]
    a = Simulation(system_ssp).run(stop_time=0.2, record=rec)
    b = Simulation(ssp_folder).run(stop_time=0.2, record=rec)
    for name in rec:
        assert np.array_equal(a[name], b[name]), name
    assert b["Controller.gap[1]"][0] == P["gap_land"]


def test_recorded_inputs_are_what_the_component_uses(system_ssp):
    r = Simulation(system_ssp).run(stop_time=0.01, record=["CurrentLoop.v[1]", "Plant.v[1]",
                                                           "Controller.i_ref[1]",
                                                           "CurrentLoop.i_ref[1]"])
    assert np.array_equal(r["Plant.v[1]"], r["CurrentLoop.v[1]"])
    assert np.array_equal(r["CurrentLoop.i_ref[1]"], r["Controller.i_ref[1]"])


def test_stop_time_must_be_whole_base_steps(system_ssp):
    with pytest.raises(SettingsError, match=r"0.00012 s is not a whole multiple of the base "
                       r"step 5e-05 s \(the nearest are 0.0001 s or 0.00015"):
        Simulation(system_ssp).run(stop_time=1.2e-4)
    with pytest.raises(SettingsError, match="not a whole multiple of the base step"):
        Simulation(system_ssp).run(stop_time=1e-6)


def test_last_slow_step_is_cut_at_the_stop_time(system_ssp):
    r = Simulation(system_ssp).run(stop_time=3e-4, record=["Controller.steps"])
    assert r.steps == {"Plant": 6, "Controller": 2, "CurrentLoop": 6}
    assert r["time"][-1] == pytest.approx(3e-4)
