"""A second, unrelated system: three plain-C Lag FMUs in a chain at two rates.

Nothing of the EMS blocks or of PythonFMU is involved.  The recursion of each
transfer rule is computed here by hand and compared with every engine.
"""

import math
import shutil

import numpy as np
import pytest

from maglev_cosim.cosim.engines import run_engine
from maglev_cosim.cosim.master import Simulation
from tests.cfmu.build_lag import build_lag_fmu

H = 0.01  # base step
TICKS = {"Lag1": 1, "Lag2": 2, "Lag3": 1}
PAR = {"Lag1": (2.0, 0.05), "Lag2": (1.0, 0.1), "Lag3": (0.5, 0.03)}  # K, T
N = 60

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="Chain">
  <ssd:System name="Chain">
    <ssd:Elements>{components}
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="Lag1" startConnector="y" endElement="Lag2" endConnector="u"/>
      <ssd:Connection startElement="Lag2" startConnector="y" endElement="Lag3" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.6">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

COMPONENT = """
      <ssd:Component name="{name}" source="resources/Lag.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="1"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="1"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/{name}.ssv"/>
        </ssd:ParameterBindings>
        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
          <osp:StepSizeHint value="{step!r}"/>
        </ssc:Annotation></ssd:Annotations>
      </ssd:Component>"""

SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  version="1.0" name="initialValues">
  <ssv:Parameters>
    <ssv:Parameter name="K"><ssv:Real value="{K!r}"/></ssv:Parameter>
    <ssv:Parameter name="T"><ssv:Real value="{T!r}"/></ssv:Parameter>
    <ssv:Parameter name="u"><ssv:Real value="{u!r}"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the C test FMU")
    folder = tmp_path_factory.mktemp("chain")
    res = folder / "resources"
    build_lag_fmu(res)
    comps = "".join(COMPONENT.format(name=n, step=TICKS[n] * H) for n in TICKS)
    (folder / "SystemStructure.ssd").write_text(SSD.format(components=comps))
    for n, (k, t) in PAR.items():
        (res / f"{n}.ssv").write_text(SSV.format(K=k, T=t, u=1.0 if n == "Lag1" else 0.0))
    return folder


def expected(rule):
    """Lag3.y at every tick under a transfer rule, by direct recursion."""
    y = dict.fromkeys(TICKS, 0.0)
    u = {"Lag1": 1.0, "Lag2": 0.0, "Lag3": 0.0}
    pub = dict(y)  # outputs at their last step end
    out = [0.0]
    for n in range(N):
        due = [c for c in TICKS if n % TICKS[c] == 0]
        for c in due:
            pub[c] = y[c]
        if n:
            if rule == "default":
                src = pub
            else:  # ecos: the latest computed outputs
                src = y
            for c in (due if rule == "default" else TICKS):
                if c == "Lag2":
                    u["Lag2"] = src["Lag1"]
                if c == "Lag3":
                    u["Lag3"] = src["Lag2"]
        for c in due:
            k, t = PAR[c]
            dt = TICKS[c] * H
            y[c] = k * u[c] + (y[c] - k * u[c]) * math.exp(-dt / t)
        out.append(y["Lag3"] if (n + 1) % TICKS["Lag3"] == 0 else pub["Lag3"])
    return np.array(out)


@pytest.mark.parametrize("mode", ["default", "libcosim", "ecos"])
def test_internal_engine_follows_its_transfer_rule(chain, mode):
    r = Simulation(chain, mode=mode).run(stop_time=N * H, record=["Lag3.y", "Lag2.steps"])
    want = expected("ecos" if mode == "ecos" else "default")
    assert np.abs(r["Lag3.y"] - want).max() < 1e-14
    assert r.steps == {"Lag1": N, "Lag2": N // 2, "Lag3": N}
    assert r["Lag2.steps"][-1] == N // 2


def test_the_rules_really_differ():
    assert np.abs(expected("default") - expected("ecos")).max() > 1e-3


@pytest.mark.engines
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_third_party_engines_on_the_c_fmus(chain, engine):
    pytest.importorskip({"libcosim": "libcosimpy", "ecos": "ecospy"}[engine])
    theirs = run_engine(engine, chain, stop_time=N * H, record=["Lag3.y"])
    ours = run_engine("internal", chain, stop_time=N * H, record=["Lag3.y"], mode=engine)
    k = len(ours["time"]) - len(theirs["time"])  # libcosim reports no t = 0 row
    assert np.abs(theirs["Lag3.y"] - ours["Lag3.y"][k:]).max() < 1e-14
