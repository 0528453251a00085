"""`maglev-cosim design`: the gains, their exact sampled-data margins and the report."""

import math
import os
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from maglev_cosim.cosim import ssp
from maglev_cosim.ems import analysis, ssp_writer
from maglev_cosim.ems import design_report as dr
from maglev_cosim.model import design, params
from maglev_cosim.model.controller_interface import CONTROLLER
from maglev_cosim.model.units import base_units

P, CL, TS = params.VEHICLE, params.CURRENT_LOOP, params.CONTROLLER["Ts"]
CASES = [(m, g) for m in design.MODES for g in dr.GAPS]


@pytest.fixture(scope="module")
def report():
    return dr.analyse()


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    return out, dr.write_report(out)


def _row(report, mode, gap):
    return next(r for r in report.rows if r.loop == mode and r.gap == gap)


@pytest.mark.parametrize(("mode", "gap"), CASES)
def test_python_control_builds_the_same_loop(report, mode, gap):
    """python-control's own c2d, series, feedback, simulation (the lift),
    stability_margins and frequency response give the numpy/scipy margins."""
    pytest.importorskip("control")
    m = _row(report, mode, gap).margins
    c = dr.control_margins(P, CL, TS, mode, report.gains[mode], gap)
    assert c["pm"] == pytest.approx(m.pm, abs=0.5)
    assert c["wc"] == pytest.approx(m.wc, rel=5e-3)
    assert c["gm_down"] == pytest.approx(m.gm_down, rel=0.01)
    assert c["gm_up"] == pytest.approx(m.gm_up, rel=0.01)
    assert c["ms"] == pytest.approx(m.ms, rel=0.01)
    assert c["ms_margins"] == pytest.approx(m.ms, rel=0.01)
    assert c["stable"] is m.stable is True


def test_every_loop_is_stable_and_keeps_40_degrees_at_5mm(report):
    for r in report.rows:
        assert r.margins.stable, (r.loop, r.gap)
        assert r.margins.rho < 1.0
        assert 0.0 < r.margins.gm_down < 1.0 < r.margins.gm_up < math.inf
        assert r.margins.ms > 1.0
        if r.gap == 5e-3:
            assert r.margins.pm >= 40.0, (r.loop, r.margins.pm)


@pytest.mark.parametrize(("mode", "gap"), [("z", 5e-3), ("alpha", 8e-3), ("beta", 11e-3)])
def test_gain_margins_are_where_a_closed_loop_pole_leaves_the_unit_circle(report, mode, gap):
    m = _row(report, mode, gap).margins
    lo = report.loops[(mode, gap)]
    assert lo.spectral_radius(m.gm_down * 1.01) < 1.0 < lo.spectral_radius(m.gm_down * 0.99)
    assert lo.spectral_radius(m.gm_up * 0.99) < 1.0 < lo.spectral_radius(m.gm_up * 1.01)


def test_exact_model_against_the_design_model(report):
    """The design's aliasing-free loop model (continuous response with exp factors for
    both holds and delays) is within 0.3 deg of the exact sampled-data loop: measured
    +0.20 / +0.28 / +0.28 deg (heave / roll / pitch) at 5 mm, +0.12 / +0.17 / +0.17 at
    8 mm, +0.09 / +0.12 / +0.12 at 11 mm (exact higher), crossovers within 0.05 %."""
    for r in report.rows:
        m = r.margins
        assert m.pm_design == pytest.approx(analysis.phase_margin(
            dr.at_gap(P, r.gap), CL, TS, r.loop, r.gains)[0])
        assert 0.0 < m.pm_difference < 0.5, (r.loop, r.gap, m.pm_difference)
        assert m.wc == pytest.approx(m.wc_design, rel=1e-3)


def test_force_step_peak_matches_the_frequency_domain_prediction(report):
    """Heave at 5 mm (roll and pitch agree as well, to 0.05 %; each costs 2 s)."""
    mode = "z"
    lo = report.loops[(mode, 5e-3)]
    r = dr.responses(lo, t_end=1.0)
    k = int(np.argmax(np.abs(r.force)))
    t = np.linspace(0.5 * r.t[k], 1.5 * r.t[k], 41)
    pred = analysis.disturbance_response(lo.vehicle, CL, TS, mode, lo.gains, t)
    peak = pred[np.argmax(np.abs(pred))]
    assert r.force[k] > 0.0  # a downward force opens the gap
    assert r.force[k] == pytest.approx(peak, rel=0.05)
    assert abs(r.force[-1]) < 1e-3 * r.force[k]  # the integrator rejects it


def test_reference_steps(report):
    r = dr.responses(report.loops[("z", 5e-3)], t_end=1.5)
    assert r.reference[0] == 0.0 and r.reference[-1] == pytest.approx(1.0, abs=1e-4)
    assert r.reference.max() > 1.2  # raw step: the PI zero overshoots
    assert r.reference_prefiltered.max() < 1.0 + 1e-3  # through the prefilter: none
    assert r.reference_prefiltered[-1] == pytest.approx(1.0, abs=1e-3)
    assert dr.responses(report.loops[("alpha", 5e-3)], t_end=0.1).prefilter is None


def test_lift_and_sample_ratio():
    af, bf = dr.fast_loop(P, CL, "z")
    phi, gam = dr.lift(af, bf, 1)
    assert np.array_equal(phi, af) and np.array_equal(gam, bf)
    phi4, gam4 = dr.lift(af, bf, 4)
    x = np.zeros(4)
    for _ in range(4):
        x = af @ x + bf[:, 0]
    assert np.allclose(gam4[:, 0], x, rtol=1e-12, atol=0.0)
    assert dr.samples_per_period(2e-4, 5e-5) == 4
    with pytest.raises(ValueError, match="whole multiple"):
        dr.samples_per_period(1.2e-4, 5e-5)


@pytest.mark.slow
def test_written_files_hold_the_computed_numbers(report, written):
    out, paths = written
    names = {p.name for p in paths}
    assert names == {"design.md", "design.csv", "gains.ssv", "bode.png", "nyquist.png",
                     "responses.png"}
    for p in paths:
        assert p.exists() and p.stat().st_size > 0
    for p in paths:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = dr.read_csv(out / "design.csv")
    assert len(rows) == len(report.rows) == 9
    for got, r in zip(rows, report.rows, strict=True):
        assert got == dr.csv_row(r)
    # the Markdown table shows the same numbers, rounded
    table = [ln for ln in (out / "design.md").read_text().splitlines()
             if ln.startswith("| ") and not ln.startswith("| loop")]
    assert len(table) == 9
    for line, r in zip(table, rows, strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0].endswith(f"({r['loop']})")
        assert float(cells[1]) == pytest.approx(r["gap_m"] * 1e3)
        assert float(cells[2].split()[0]) == pytest.approx(r["Kp"], rel=1e-5)
        assert float(cells[7]) == pytest.approx(r["pm_deg"], abs=0.005)
        assert float(cells[8]) == pytest.approx(r["wc_rad_s"], abs=0.005)
        assert float(cells[9].split()[0]) == pytest.approx(r["gm_down"], abs=5e-5)
        assert float(cells[10].split()[0]) == pytest.approx(r["gm_up"], abs=5e-5)
        assert float(cells[11]) == pytest.approx(r["ms"], abs=5e-5)
        assert cells[12] == ("yes" if r["stable"] else "NO")
    text = (out / "design.md").read_text()
    assert "wc = 2.2 x" in text and "wz = wc/3" in text and "wd = 8 wc" in text


def test_gains_ssv_round_trips_validates_and_the_system_reads_it(report, written, tmp_path):
    out, _ = written
    gains = out / "gains.ssv"
    expected = design.gains_to_parameters(report.gains)
    assert dr.read_gains(gains) == expected  # exact: repr round-trips
    import fmpy.ssp
    from lxml import etree

    schema = etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema",
                                               "SystemStructureParameterValues.xsd"))
    assert schema.validate(etree.parse(str(gains))), schema.error_log
    root = ET.parse(gains).getroot()
    assert root.get("version") == "1.0" and root.get("name") == "initialValues"
    # the system reads it as a parameter set bound to the Controller over its own
    ssp_writer.write_sources(tmp_path)
    (tmp_path / "resources" / "gains.ssv").write_bytes(gains.read_bytes())
    tree = ET.parse(tmp_path / ssp.SSD_NAME)
    comp = next(c for c in tree.getroot().iter(ssp.q("ssd:Component"))
                if c.get("name") == "Controller")
    for c in tree.getroot().iter(ssp.q("ssd:Component")):
        (tmp_path / c.get("source")).write_bytes(b"")  # the reader only needs them to exist
    ET.SubElement(comp.find("ssd:ParameterBindings", ssp.NS), ssp.q("ssd:ParameterBinding"),
                  source="resources/gains.ssv")
    (tmp_path / ssp.SSD_NAME).write_bytes(ssp.pretty(tree.getroot()))
    system = ssp.read(tmp_path)  # validates the SSD and both parameter sets
    ctrl = system.components["Controller"]
    for k, v in expected.items():
        assert ctrl.parameters[k] == v
        assert ctrl.parameter_units[k].unit == CONTROLLER[k].unit
        assert ctrl.parameter_units[k].file == "resources/gains.ssv"
        assert ctrl.parameter_units[k].definition[0] == base_units(CONTROLLER[k].unit)


def test_another_controller_rate():
    """At 2 kHz (N = 10 current-loop samples per period) the redesigned loops keep
    >= 40 deg in the exact model too, and python-control agrees."""
    rep = dr.analyse(ts=5e-4, gaps=(5e-3,))
    for r in rep.rows:
        assert r.margins.stable and r.margins.pm >= 40.0, (r.loop, r.margins.pm)
    r = _row(rep, "alpha", 5e-3)
    c = dr.control_margins(P, CL, 5e-4, "alpha", r.gains, 5e-3)
    assert c["pm"] == pytest.approx(r.margins.pm, abs=0.5)
    assert c["gm_up"] == pytest.approx(r.margins.gm_up, rel=0.01)


def test_a_heavier_vehicle_gets_other_gains_and_keeps_40_degrees(report):
    heavy = dr.analyse({**P, "M": 260.0}, gaps=(5e-3,))
    assert heavy.parameters.keys() == report.parameters.keys()
    for m in design.MODES:
        assert heavy.gains[m].Kp != pytest.approx(report.gains[m].Kp, rel=1e-3)
    for r in heavy.rows:
        assert r.margins.stable and r.margins.pm >= 40.0, (r.loop, r.margins.pm)
