"""Time events through libcosim's own scenario support (cosim/libcosim_scenario.py).

The three-Lag chain of test_generic_ssp (Lag1 and Lag3 every base step, Lag2 every
second one) gets events on an unconnected input at a base-grid time and off the grid,
and on a tunable parameter of the slower component; libcosim runs it from the scenario
file that `scenario_json` writes, loaded by `load_into`, and a hand recursion of our
rule (an event acts from the first step start of its component at or after its time,
and stays) gives the expected values.  libcosim runs in a child process, as in
`third_party` (and because an unknown variable name crashes libcosim's parser).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import pytest

from maglev_cosim.cosim import libcosim_scenario as lcs
from tests.cfmu.build_lag import build_lag_fmu
from tests.test_generic_ssp import COMPONENT, PAR, SSD, SSV, TICKS, H

N = 60  # ticks: 0.6 s
NS = round(H * 1e9)
STEP_OF = {c: k * H for c, k in TICKS.items()}
EVENTS = [
    (0.1, "Lag1", "u", 3.0),     # on the base grid
    (0.234, "Lag1", "u", -1.0),  # off the grid: from 0.24
    (0.31, "Lag2", "K", 2.5),    # Lag2 steps at even ticks: from 0.32
    (0.34, "Lag2", "K", 4.0),    # these two land on Lag2's step at 0.34; ours applies
    (0.33, "Lag2", "K", 3.0),    # them in time order, so 4.0 holds from 0.34
    (0.455, "Lag3", "K", 2.0),   # off the grid on the third: from 0.46
]
RECORD = [("Lag1", "y"), ("Lag2", "y"), ("Lag3", "y"), ("Lag1", "u"), ("Lag2", "K"),
          ("Lag3", "K")]

# the child: one libcosim execution per job, loaded with load_into, stepped N times
CHILD = r"""
import json, sys
from libcosimpy import _internal
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from maglev_cosim.cosim.libcosim_scenario import load_into
from maglev_cosim.errors import CosimError

a = json.loads(sys.argv[1])
log_output_level(CosimLogLevel.ERROR)
out = []
for job in a["jobs"]:
    ex = CosimExecution.from_ssp_file(a["folder"], step_size=a["ns"])
    if job.get("raw"):  # libcosimpy alone, no checks of ours
        man = CosimManipulator.create_scenario_manager()
        ex.add_manipulator(man)
        ok = ex.load_scenario(man, job["scenario"])
        out.append({"loaded": ok, "message": "" if ok else _internal.get_last_error_message()})
        continue
    try:
        load_into(ex, job["scenario"])
    except CosimError as exc:
        out.append({"error": str(exc)})
        continue
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for c, i in idx.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for _ in range(a["n"]):
        if not ex.step(1):
            raise SystemExit(_internal.get_last_error_message())
        rows.append([obs.last_real_values(idx[c], [refs[c][v]])[0] for c, v in a["record"]])
    out.append({"rows": rows})
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    pytest.importorskip("libcosimpy")
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the C test FMU")
    folder = tmp_path_factory.mktemp("lcs_chain")
    res = folder / "resources"
    build_lag_fmu(res)
    comps = "".join(COMPONENT.format(name=n, step=TICKS[n] * H) for n in TICKS)
    (folder / "SystemStructure.ssd").write_text(SSD.format(components=comps))
    for n, (k, t) in PAR.items():
        (res / f"{n}.ssv").write_text(SSV.format(K=k, T=t, u=1.0 if n == "Lag1" else 0.0))
    return folder


def run_child(folder, jobs, n=N):
    """The child's output per job: {"rows"}, {"error"} or {"loaded", "message"}."""
    arg = json.dumps({"folder": str(folder), "ns": NS, "n": n, "record": RECORD,
                      "jobs": jobs})
    proc = subprocess.run([sys.executable, "-c", CHILD, arg], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def expected(events, n=N):
    """RECORD after every base step, by hand: the chain's sample-and-hold recursion (as
    test_generic_ssp.expected) with each event set at the first step start of its
    component at or after its base tick, in (tick, list position) order."""
    par = {c: {"K": k, "T": t} for c, (k, t) in PAR.items()}
    u = {"Lag1": 1.0, "Lag2": 0.0, "Lag3": 0.0}
    y = dict.fromkeys(TICKS, 0.0)
    pub = dict(y)
    shown = {c: (0.0, u[c], par[c]["K"]) for c in TICKS}
    todo = sorted((max(0, math.ceil(t / H - 1e-9)), pos, c, v, x)
                  for pos, (t, c, v, x) in enumerate(events))
    rows = []
    for tick in range(n):
        due = [c for c in TICKS if tick % TICKS[c] == 0]
        for c in due:
            pub[c] = y[c]
        if tick:
            for c in due:
                if c == "Lag2":
                    u["Lag2"] = pub["Lag1"]
                if c == "Lag3":
                    u["Lag3"] = pub["Lag2"]
        for k, _, c, v, x in todo:
            if c in due and k <= tick:
                if v == "u":
                    u[c] = x
                else:
                    par[c][v] = x
        todo = [e for e in todo if not (e[2] in due and e[0] <= tick)]
        for c in due:
            k, t = par[c]["K"], par[c]["T"]
            y[c] = k * u[c] + (y[c] - k * u[c]) * math.exp(-TICKS[c] * H / t)
        for c in TICKS:  # libcosim's last-value observer: as read after the last step
            if (tick + 1) % TICKS[c] == 0:  # that ended by now
                shown[c] = (y[c], u[c], par[c]["K"])
        rows.append([shown["Lag1"][0], shown["Lag2"][0], shown["Lag3"][0], shown["Lag1"][1],
                     shown["Lag2"][2], shown["Lag3"][2]])
    return rows


def max_diff(a, b):
    return max(abs(p - q) for ra, rb in zip(a, b, strict=True) for p, q in zip(ra, rb, strict=True))


# ------------------------------------------------------------ the document, no engine
def test_scenario_json_moves_times_to_the_component_step_start():
    doc = lcs.scenario_json(EVENTS, end=N * H, description="chain", step_of=STEP_OF,
                            base_step=H)
    assert doc["description"] == "chain" and doc["end"] == pytest.approx(0.6)
    got = [(e["time"], e["model"], e["variable"], e["value"]) for e in doc["events"]]
    assert got == [(0.1, "Lag1", "u", 3.0), (0.24, "Lag1", "u", -1.0),
                   (0.32, "Lag2", "K", 2.5), (0.34, "Lag2", "K", 4.0),
                   (0.46, "Lag3", "K", 2.0)]
    assert {e["action"] for e in doc["events"]} == {"override"}


def test_scenario_json_values_by_type_and_refusals():
    doc = lcs.scenario_json([(0.0, "A", "n", 3.0), (0.0, "A", "b", 1), (0.0, "A", "x", 2)],
                            end=1.0, types={("A", "n"): "Integer", ("A", "b"): "Boolean",
                                            ("A", "x"): "Real"})
    vals = {e["variable"]: e["value"] for e in doc["events"]}
    assert vals == {"n": 3, "b": True, "x": 2.0}
    assert type(vals["n"]) is int and type(vals["x"]) is float
    with pytest.raises(ValueError, match="whole number"):
        lcs.scenario_json([(0.0, "A", "n", 3.5)], 1.0, types={("A", "n"): "Integer"})
    with pytest.raises(ValueError, match="Enumeration"):
        lcs.scenario_json([(0.0, "A", "e", 1)], 1.0, types={("A", "e"): "Enumeration"})
    with pytest.raises(ValueError, match="outside the run"):
        lcs.scenario_json([(1.5, "A", "x", 1.0)], 1.0)
    with pytest.raises(ValueError, match="no step size"):
        lcs.scenario_json([(0.5, "B", "x", 1.0)], 1.0, step_of={"A": 0.1})
    with pytest.raises(ValueError, match="whole multiple"):
        lcs.scenario_json([(0.5, "A", "x", 1.0)], 1.0, step_of={"A": 0.015}, base_step=0.01)
    # an event that would first act at the end of the run is left out
    assert lcs.scenario_json([(0.95, "A", "x", 1.0)], 1.0, step_of={"A": 0.1})["events"] == []


# ------------------------------------------------------------------------ libcosim
@pytest.mark.engines
def test_libcosim_applies_the_events_like_our_rule(chain, tmp_path):
    path = lcs.write(tmp_path / "events.json", EVENTS, end=N * H, step_of=STEP_OF,
                     base_step=H)
    # times not moved: libcosim's own rule gives the same here (no two events on one
    # variable within one base step)
    as_given = lcs.write(tmp_path / "as_given.json", EVENTS, end=N * H)
    moved, unmoved = run_child(chain, [{"scenario": str(path)}, {"scenario": str(as_given)}])
    want = expected(EVENTS)
    assert max_diff(moved["rows"], want) < 1e-12
    assert max_diff(unmoved["rows"], want) < 1e-12
    # and the events changed the run: from their steps on, and they stay
    col = {k: i for i, k in enumerate(RECORD)}
    u, k2 = [r[col["Lag1", "u"]] for r in want], [r[col["Lag2", "K"]] for r in want]
    assert u[9] == 1.0 and u[10:24] == [3.0] * 14 and u[24:] == [-1.0] * (N - 24)
    # Lag2's K as read after its steps [32, 34] (2.5) and [34, 36] (4.0) end
    assert k2[:33] == [1.0] * 33 and k2[33:35] == [2.5] * 2 and k2[35:] == [4.0] * (N - 35)
    assert max_diff(want, expected([])) > 0.1


@pytest.mark.engines
def test_without_end_libcosim_drops_the_last_override_after_one_step(chain, tmp_path):
    """Why `scenario_json` always writes `end`: without it libcosim removes every
    modifier one base step after the last event fired."""
    path = tmp_path / "no_end.json"
    path.write_text(json.dumps({"events": [
        {"time": 0.1, "model": "Lag1", "variable": "u", "action": "override", "value": 3.0},
        {"time": 0.31, "model": "Lag2", "variable": "K", "action": "override", "value": 2.5},
    ]}))
    (res,) = run_child(chain, [{"scenario": str(path)}], n=40)
    u = [r[RECORD.index(("Lag1", "u"))] for r in res["rows"]]
    k2 = [r[RECORD.index(("Lag2", "K"))] for r in res["rows"]]
    assert u[10:31] == [3.0] * 21  # held while an event was still to come ...
    assert u[31] == 3.0 and u[32:] == [1.0] * 8  # ... then back to the initial value
    assert k2 == [1.0] * 40  # removed at 0.32, before the slow Lag2's next step


@pytest.mark.engines
def test_load_into_names_the_file_in_every_refusal(chain, tmp_path):
    def doc(**event):
        e = {"time": 0.1, "model": "Lag1", "variable": "u", "action": "override",
             "value": 3.0} | event
        return {"events": [e], "end": 0.6}

    cases = {
        "variable": (doc(variable="nope"), "component Lag1 has no variable 'nope'"),
        "model": (doc(model="Lag9"), "no component 'Lag9'"),
        "action": (doc(action="scale"), "Can't process unrecognized modifier kind: scale"),
        "integer": (doc(variable="steps", value=3.0), "bad conversion"),
        "bool": (doc(value=True), "bad conversion"),
        "time": ({"events": [{"model": "Lag1", "variable": "u", "action": "override",
                              "value": 1.0}]}, 'first invalid key: "time"'),
        "json": ("{not json", "cannot be read"),
    }
    jobs = []
    for name, (content, _) in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_text(content if isinstance(content, str) else json.dumps(content))
        jobs.append({"scenario": str(p)})
    # libcosim's own check of a model name (ours passes it through to libcosim)
    raw = tmp_path / "raw_model.json"
    raw.write_text(json.dumps(doc(model="Lag9")))
    jobs.append({"scenario": str(raw), "raw": True})
    # the same value written with its type is accepted
    typed = lcs.write(tmp_path / "typed.json", [(0.1, "Lag1", "steps", 3.0)], 0.6,
                      types={("Lag1", "steps"): "Integer"})
    jobs.append({"scenario": str(typed)})
    *results, raw_res, typed_res = run_child(chain, jobs, n=2)
    for (name, (_, message)), res in zip(cases.items(), results, strict=True):
        assert "error" in res, name
        assert str(tmp_path / f"{name}.json") in res["error"], res["error"]
        assert message in res["error"], res["error"]
    assert "libcosim refused" in results[2]["error"]  # from libcosim, not our check
    assert raw_res == {"loaded": False, "message": "Can't find model with name: Lag9"}
    assert "rows" in typed_res


@pytest.mark.engines
def test_libcosim_alone_does_not_refuse_an_unknown_variable(chain, tmp_path):
    """Why `load_into` checks the names first: libcosim's parser dereferences the empty
    result of find_variable (a SIGSEGV with libcosimpy 0.0.6)."""
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"events": [{"time": 0.1, "model": "Lag1", "variable": "nope",
                                            "action": "override", "value": 1.0}]}))
    arg = json.dumps({"folder": str(chain), "ns": NS, "n": 1, "record": RECORD,
                      "jobs": [{"scenario": str(path), "raw": True}]})
    proc = subprocess.run([sys.executable, "-c", CHILD, arg], capture_output=True,
                          text=True, timeout=60)
    loaded = proc.returncode == 0 and json.loads(proc.stdout.splitlines()[-1])[0]["loaded"]
    assert not loaded
