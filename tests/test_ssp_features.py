"""SSP features are honoured or refused, never silently dropped: parameter units,
connector units, connection transformations, and the elements not implemented.

Every system is the three-Lag chain of tests/test_generic_ssp.py (plain-C FMUs, two
rates), checked against its hand recursion (tests/ssp_cases/chain.py).
"""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from maglev_cosim.cosim import ssp, transforms
from maglev_cosim.cosim.engines import run_engine
from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.cosim.materialize import materialize
from maglev_cosim.errors import CosimError, SspError
from tests.ssp_cases.chain import H, N, expected, lag_with_units, unit_xml, write_chain

STOP = N * H
MODES = {"default": "default", "libcosim": "default", "ecos": "ecos"}  # mode -> rule
ENGINE_MODULE = {"libcosim": "libcosimpy", "ecos": "ecospy"}
MS = unit_xml("ms", factor=0.001, s=1)
AMPERE = {"A": {"A": "1"}, "mA": {"A": "1", "factor": "0.001"}}


@pytest.fixture(scope="module")
def lag_a(lag, tmp_path_factory):
    """Lag with u, y (and y0) in A; and in mA."""
    d = tmp_path_factory.mktemp("lag_units")
    return {unit: lag_with_units(lag, d / f"Lag_{unit}.fmu", dict.fromkeys(("u", "y", "y0"), unit),
                                 AMPERE)
            for unit in ("A", "mA")}


def y3(folder, mode="default", **kw):
    return Simulation(folder, mode=mode, **kw).run(stop_time=STOP, record=["Lag3.y"])["Lag3.y"]


def engine_or_skip(engine):
    pytest.importorskip(ENGINE_MODULE[engine])


def against_internal(folder, engine):
    theirs = run_engine(engine, folder, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    ours = y3(folder, mode=engine)
    return np.abs(theirs - ours[len(ours) - len(theirs):]).max()  # libcosim: no t = 0 row


# ------------------------------------------------------------------ parameter units
@pytest.fixture(scope="module")
def ms_chain(lag, tmp_path_factory):
    """Lag2.T = 100 ms, "ms" defined in Lag2.ssv's ssv:Units."""
    return write_chain(tmp_path_factory.mktemp("ms"), lag,
                       params={"Lag2": {"T": (100.0, "ms")}}, ssv_units={"Lag2": MS})


@pytest.fixture(scope="module")
def s_chain(lag, tmp_path_factory):
    return write_chain(tmp_path_factory.mktemp("s"), lag, params={"Lag2": {"T": (0.1, "s")}})


@pytest.mark.parametrize("mode", MODES)
def test_a_value_in_ms_is_set_in_seconds(ms_chain, s_chain, mode):
    assert Simulation(ms_chain).start_value("Lag2.T") == 0.1
    got = y3(ms_chain, mode)
    assert np.array_equal(got, y3(s_chain, mode))
    assert np.abs(got - expected(MODES[mode])).max() < 1e-14
    # the numbers: y(0.6) = 0.99125 (T = 100 s, unconverted, gave 0.00497)
    assert abs(got[-1] - 0.99125) < 1e-5 if mode != "ecos" else got[-1] > 0.99


def test_the_same_unit_name_is_no_conversion(lag, tmp_path):
    value = 0.1 + 1e-17 * 3  # any double: set bit for bit
    folder = write_chain(tmp_path, lag, params={"Lag2": {"T": (value, "s")}},
                         ssv_units={"Lag2": unit_xml("s", factor=1.0000001, s=1)})
    assert Simulation(folder).start_value("Lag2.T") == value


def test_inline_parameter_values_convert_too(lag, tmp_path):
    folder = write_chain(tmp_path, lag, ssd_units=MS)
    ssd = folder / "SystemStructure.ssd"
    inline = ('<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
              'name="inline"><ssv:Parameters><ssv:Parameter name="T"><ssv:Real value="100.0" '
              'unit="ms"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
              "</ssd:ParameterValues></ssd:ParameterBinding>")
    text, n = re.subn(r'(<ssd:ParameterBinding source="resources/Lag2.ssv">\s*'
                      r"</ssd:ParameterBinding>)", r"\1" + inline, ssd.read_text())
    assert n == 1
    ssd.write_text(text)
    s = ssp.read(folder)  # the later binding wins, with its unit and its file
    assert s.components["Lag2"].parameter_units["T"].file == "SystemStructure.ssd"
    assert Simulation(folder).start_value("Lag2.T") == 0.1


def test_an_override_is_in_the_fmus_unit(ms_chain):
    assert Simulation(ms_chain, parameters={"Lag2.T": 0.2}).start_value("Lag2.T") == 0.2


def test_units_with_an_offset_convert(lag, tmp_path):
    # T in "cs" (centiseconds) with a whimsical offset: SI = 0.01 * v + 0.02
    folder = write_chain(tmp_path, lag, params={"Lag2": {"T": (8.0, "cs")}},
                         ssd_units=unit_xml("cs", factor=0.01, offset=0.02, s=1))
    assert Simulation(folder).start_value("Lag2.T") == pytest.approx(0.1, abs=1e-16)


def test_a_unit_of_another_dimension_is_refused(lag, tmp_path):
    folder = write_chain(tmp_path, lag, params={"Lag2": {"T": (100.0, "mm")}},
                         ssv_units={"Lag2": unit_xml("mm", factor=0.001, m=1)})
    with pytest.raises(SspError) as err:
        Simulation(folder)
    msg = str(err.value)
    for part in ("component Lag2", "parameter T", "'mm'", "'s'", "resources/Lag2.ssv",
                 "different dimensions"):
        assert part in msg, part


def test_an_undefined_unit_is_refused(lag, tmp_path):
    folder = write_chain(tmp_path, lag, params={"Lag2": {"T": (100.0, "fortnight")}})
    with pytest.raises(SspError, match=r"component Lag2 .*parameter T .*unit 'fortnight' is "
                                       r"not defined"):
        Simulation(folder)


@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_engines_get_the_value_in_the_fmus_unit(ms_chain, s_chain, engine):
    engine_or_skip(engine)
    assert against_internal(ms_chain, engine) < 1e-14
    theirs = run_engine(engine, ms_chain, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    ref = run_engine(engine, s_chain, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    assert np.array_equal(theirs, ref)


def test_materialize_writes_values_in_the_fmus_unit(ms_chain, tmp_path):
    out = materialize(ssp.read(ms_chain), tmp_path / "m")
    ssv = ET.parse(out / "resources" / "Lag2.ssv").getroot()
    t = [p for p in ssv.iter(ssp.q("ssv:Parameter")) if p.get("name") == "T"][0]
    real = t.find("ssv:Real", ssp.NS)
    assert float(real.get("value")) == 0.1 and real.get("unit") is None


# ------------------------------------------------------------ LinearTransformation
LT = '<ssc:LinearTransformation factor="2.0" offset="1.0"/>'


@pytest.fixture(scope="module")
def lt_chain(lag, tmp_path_factory):
    return write_chain(tmp_path_factory.mktemp("lt"), lag, connection_body={"Lag2": LT})


@pytest.mark.parametrize("mode", MODES)
def test_linear_transformation_on_a_connection(lt_chain, mode):
    r = Simulation(lt_chain, mode=mode).run(stop_time=STOP, record=["Lag3.y", "Lag2.u"])
    want = expected(MODES[mode], factor=2.0, offset=1.0)
    assert np.abs(r["Lag3.y"] - want).max() < 1e-14
    assert r["Lag2.u"][0] == 1.0  # 2 * Lag1.y(0) + 1, from initialization on
    assert np.abs(want - expected(MODES[mode])).max() > 0.1  # it does change the result


@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_linear_transformation_in_the_engines(lt_chain, engine):
    engine_or_skip(engine)
    theirs = run_engine(engine, lt_chain, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    want = expected(MODES[engine], factor=2.0, offset=1.0)
    assert np.abs(theirs - want[len(want) - len(theirs):]).max() < 1e-14


def test_linear_transformation_defaults(lag, tmp_path):
    folder = write_chain(tmp_path, lag, connection_body={
        "Lag2": '<ssc:LinearTransformation offset="0.5"/>',
        "Lag3": '<ssc:LinearTransformation factor="3.0"/>'})
    s = ssp.read(folder)
    assert [c.linear for c in s.connections] == [(1.0, 0.5), (3.0, 0.0)]
    # materialized for the engines: both attributes written (ecos reads a missing one as 0)
    out = materialize(s, tmp_path / "m")
    text = (out / "SystemStructure.ssd").read_text()
    assert 'factor="1.0" offset="0.5"' in text and 'factor="3.0" offset="0.0"' in text


# ------------------------------------------------------------------ connector units
@pytest.fixture(scope="module")
def a_chain(lag_a, tmp_path_factory):
    """Every Lag in A, connectors in A."""
    units = {(n, v): "A" for n in ("Lag1", "Lag2", "Lag3") for v in ("u", "y")}
    return write_chain(tmp_path_factory.mktemp("a"), lag_a["A"], connector_units=units,
                       fmus=dict.fromkeys(("Lag1", "Lag2", "Lag3"), lag_a["A"]),
                       ssd_units=unit_xml("A", A=1) + unit_xml("mA", factor=0.001, A=1))


def ma_chain(lag_a, folder, connectors):
    """Lag2 in mA, Lag1 and Lag3 in A; Lag2's connectors in `connectors`."""
    units = {(n, v): "A" for n in ("Lag1", "Lag3") for v in ("u", "y")}
    units.update({("Lag2", "u"): connectors, ("Lag2", "y"): connectors})
    return write_chain(folder, lag_a["A"], connector_units=units,
                       fmus={"Lag1": lag_a["A"], "Lag2": lag_a["mA"], "Lag3": lag_a["A"]},
                       ssd_units=unit_xml("A", A=1) + unit_xml("mA", factor=0.001, A=1))


@pytest.mark.parametrize("connectors", ["mA", "A"])
@pytest.mark.parametrize("mode", MODES)
def test_a_milliampere_input_converts(a_chain, lag_a, tmp_path, connectors, mode):
    """connectors "mA": A -> mA between the connectors; "A": between Lag2's connectors
    and its variables."""
    folder = ma_chain(lag_a, tmp_path, connectors)
    r = Simulation(folder, mode=mode).run(stop_time=STOP, record=["Lag3.y", "Lag2.y"])
    ref = Simulation(a_chain, mode=mode).run(stop_time=STOP, record=["Lag3.y", "Lag2.y"])
    assert np.abs(r["Lag3.y"] - ref["Lag3.y"]).max() < 1e-12
    assert np.abs(r["Lag2.y"] - 1000 * ref["Lag2.y"]).max() < 1e-9  # Lag2 itself in mA
    assert np.abs(ref["Lag3.y"] - expected(MODES[mode])).max() < 1e-14


@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_unit_conversion_in_the_engines(a_chain, lag_a, tmp_path, engine):
    engine_or_skip(engine)
    folder = ma_chain(lag_a, tmp_path, "mA")
    theirs = run_engine(engine, folder, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    ref = run_engine(engine, a_chain, stop_time=STOP, record=["Lag3.y"])["Lag3.y"]
    assert np.abs(theirs - ref).max() < 1e-12


def test_materialize_folds_unit_conversions_into_the_transformation(lag_a, tmp_path):
    folder = ma_chain(lag_a, tmp_path / "src", "A")  # Lag2's variables in mA
    out = materialize(ssp.read(folder), tmp_path / "m")
    root = ET.parse(out / "SystemStructure.ssd").getroot()
    cons = root.findall(".//ssd:Connection", ssp.NS)
    lts = [c.find("ssc:LinearTransformation", ssp.NS) for c in cons]
    assert [float(x.get("factor")) for x in lts] == [1000.0, 0.001]
    assert [float(x.get("offset")) for x in lts] == [0.0, 0.0]
    s = ssp.read(out)  # Lag2's connectors now have their variables' unit (none written)
    assert s.components["Lag2"].connectors["u"].unit is None
    assert np.abs(y3(out) - y3(folder)).max() < 1e-15


def test_transformation_after_the_unit_conversion(lag_a, tmp_path):
    """SSP 1.0: target = factor * source + offset with the source already converted to
    the target's unit; suppressUnitConversion drops the conversion between connectors."""
    for suppress, want in ((False, (2000.0, 1.0)), (True, (2.0, 1.0))):
        folder = ma_chain(lag_a, tmp_path / str(suppress), "mA")
        ssd = folder / "SystemStructure.ssd"
        attr = ' suppressUnitConversion="true"' if suppress else ""
        ssd.write_text(ssd.read_text().replace(
            'endElement="Lag2" endConnector="u"/>',
            f'endElement="Lag2" endConnector="u"{attr}>{LT}</ssd:Connection>'))
        s = ssp.read(folder)
        fmus = {n: Fmu(c.source) for n, c in s.components.items()}
        assert transforms.connection_maps(s, fmus)[s.connections[0]] == want


def test_connector_and_variable_of_another_dimension_are_refused(lag_a, tmp_path):
    folder = ma_chain(lag_a, tmp_path, "V")
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace(
        "</ssd:Units>", unit_xml("V", kg=1, m=2, s=-3, A=-1) + "</ssd:Units>"))
    # the connectors A -> V are refused when read ...
    with pytest.raises(SspError, match=r"Lag1.y -> Lag2.u: unit 'A' to 'V'.*different"):
        ssp.read(folder)
    # ... and a V connector on an mA variable when the FMU is known
    ssd.write_text(ssd.read_text().replace('endConnector="u"/>', 'endConnector="u" '
                                           'suppressUnitConversion="true"/>'))
    with pytest.raises(CosimError, match=r"component Lag2 \(Lag2.fmu\): u has unit 'mA', the "
                                        r"connector 'V'.*different dimensions"):
        Simulation(folder)


# --------------------------------------------------------------- refused elements
SUB_SYSTEM = """
      <ssd:System name="Sub"><ssd:Elements>
        <ssd:Component name="Inner" source="resources/Lag.fmu"/>
      </ssd:Elements></ssd:System>"""
DICT_REF = """
      <ssd:SignalDictionaryReference name="Bus" dictionary="bus"/>"""
DICTS = """
    <ssd:SignalDictionaries>
      <ssd:SignalDictionary name="bus" source="resources/bus.ssb"/>
    </ssd:SignalDictionaries>"""
SYS_CONNECTORS = """
    <ssd:Connectors>
      <ssd:Connector name="in" kind="input"><ssc:Real unit="1"/></ssd:Connector>
    </ssd:Connectors>"""
SYS_CONNECTION = """
      <ssd:Connection startConnector="in" endElement="Lag1" endConnector="u"/>"""
MAPPINGS = {
    "BooleanMappingTransformation": '<ssc:MapEntry source="true" target="false"/>',
    "IntegerMappingTransformation": '<ssc:MapEntry source="1" target="2"/>',
    "EnumerationMappingTransformation": '<ssc:MapEntry source="a" target="b"/>',
}

REFUSED = {
    "nested system": (dict(extra_elements=SUB_SYSTEM), r"ssd:System 'Sub'.*nested"),
    "signal dictionary reference": (dict(extra_elements=DICT_REF),
                                    r"ssd:SignalDictionaryReference 'Bus'"),
    "signal dictionaries": (dict(system_extra=DICTS), r"ssd:SignalDictionaries"),
    "parameter mapping": (dict(binding_body={"Lag2": '<ssd:ParameterMapping '
                                             'source="resources/Lag2.ssm"/>'}),
                          r"component Lag2, ssd:ParameterBinding source='resources/Lag2.ssv':"
                          r" ssd:ParameterMapping 'resources/Lag2.ssm'"),
    "binding type": (dict(binding_attrs={"Lag2": ' type="application/x-cdf"'}),
                     r"component Lag2, ssd:ParameterBinding .*type 'application/x-cdf'"),
    "binding inside the component": (dict(binding_attrs={"Lag2": ' sourceBase="component"'}),
                                     r"component Lag2, ssd:ParameterBinding .*sourceBase"),
    "component type": (dict(component_attrs={"Lag3": ' type="application/x-ssp-package"'}),
                       r"component Lag3: type 'application/x-ssp-package'"),
    "model exchange": (dict(component_attrs={"Lag3": ' implementation="ModelExchange"'}),
                       r"component Lag3: implementation 'ModelExchange'"),
    "system connector": (dict(system_connectors=SYS_CONNECTORS, extra_connections=SYS_CONNECTION),
                         r"ssd:Connection \(system\).in -> Lag1.u: connections to the system"),
    **{m: (dict(connection_body={"Lag3": f"<ssc:{m}>{e}</ssc:{m}>"}),
           rf"ssd:Connection Lag2.y -> Lag3.u: ssc:{m} is not supported")
       for m, e in MAPPINGS.items()},
}


@pytest.mark.parametrize("case", REFUSED)
def test_unsupported_feature_is_refused_naming_it_and_the_file(lag, tmp_path, case):
    kw, pattern = REFUSED[case]
    folder = write_chain(tmp_path, lag, **kw)
    with pytest.raises(SspError, match=r"^SystemStructure\.ssd: .*" + pattern) as err:
        ssp.read(folder)
    assert "not supported" in str(err.value)
    # and so is every engine path (they all read the SSP first)
    with pytest.raises(SspError):
        run_engine("internal", folder, stop_time=STOP)


def test_valid_ssp_for_the_refused_cases(lag, tmp_path):
    """The refused files are valid SSP 1.0: the refusal is ours, not the schema's."""
    for case, (kw, _) in REFUSED.items():
        folder = write_chain(tmp_path / re.sub(r"\W", "_", case), lag, **kw)
        tree = ET.parse(folder / "SystemStructure.ssd")
        ssp._validate(tree, "SystemStructureDescription.xsd", case)
