"""The house: wings that import only what they may, signals found by name, reference
results as data, one reading of the SSP per run, one error path."""

import subprocess
import sys
import textwrap
import zipfile

import pytest

from maglev_cosim.cosim import ssp
from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.ems import cli, reference
from maglev_cosim.ems.build import specs
from maglev_cosim.ems.closed_loop import MODELS
from maglev_cosim.ems.system import BLOCKS, INTERFACES
from maglev_cosim.errors import FmuError
from maglev_cosim.fmi.build import FmuSpec, build_fmu
from tests.helpers import ROOT, input_sequence, run_fmu, run_module


def test_the_master_imports_nothing_of_the_vehicle():
    code = textwrap.dedent("""
        import sys
        import maglev_cosim.cosim.master, maglev_cosim.cosim.ssp, maglev_cosim.cosim.engines
        import maglev_cosim.cosim.materialize, maglev_cosim.cosim.third_party
        bad = sorted(m for m in sys.modules if m.startswith(("maglev_cosim.model",
                     "maglev_cosim.ems", "maglev_cosim.fmi")))
        print(bad)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_the_models_import_only_the_standard_library():
    code = textwrap.dedent("""
        import sys
        before = set(sys.modules)
        import maglev_cosim.model.plant, maglev_cosim.model.controller
        import maglev_cosim.model.current_loop, maglev_cosim.model.design
        new = {m.split(".")[0] for m in set(sys.modules) - before}
        print(sorted(new - set(sys.stdlib_module_names) - {"maglev_cosim"}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def _reordered_entry(tmp_path, block):
    """An FMU entry module whose block declares its variables in reverse order."""
    folder = {"Plant": "plant", "Controller": "controller", "CurrentLoop": "current_loop"}
    model = f"maglev_cosim.model.{folder[block]}"
    entry = tmp_path / f"{folder[block]}_fmu.py"
    entry.write_text(textwrap.dedent(f"""
        from maglev_cosim.fmi.slave import BlockSlave
        from {model} import {block} as _Model


        class _Reordered(_Model):
            interface = _Model.interface.reordered(
                [v.name for v in reversed(_Model.interface.variables)])


        class {block}(BlockSlave):
            interface = _Reordered.interface
            model_class = _Reordered
    """))
    return entry


@pytest.mark.slow
@pytest.mark.parametrize("block", list(BLOCKS))
def test_another_order_of_the_declaration_maps_every_signal(fmu_dir, tmp_path, block):
    itf = INTERFACES[block]
    names = [v.name for v in itf.variables]
    rev = itf.reordered(list(reversed(names)))

    class Reordered(MODELS[block]):
        interface = rev

    seq = input_sequence(block, 60, seed=3)
    dt = itf.default_step
    out_names = [v.name for v in itf.outputs]
    rev_out = [v.name for v in rev.outputs]
    assert rev_out != out_names
    # plain models: the same outputs by name
    plain = run_module(block, seq, dt, {})
    plain_rev = run_module(block, seq, dt, {}, model_class=Reordered)
    for a, b in zip(plain, plain_rev, strict=True):
        assert dict(zip(out_names, a, strict=True)) == dict(zip(rev_out, b, strict=True))
    # FMUs: value references differ, outputs by name are bit-identical
    entry = _reordered_entry(tmp_path, block)
    fmu = build_fmu(FmuSpec(block, entry), tmp_path / "out")
    vr = {v.name: v.valueReference for v in Fmu(fmu).md.modelVariables}
    vr0 = {v.name: v.valueReference for v in Fmu(fmu_dir / f"{block}.fmu").md.modelVariables}
    assert vr != vr0 and set(vr) == set(vr0)
    got = run_fmu(fmu, block, seq, dt, {})
    assert got == run_fmu(fmu_dir / f"{block}.fmu", block, seq, dt, {})
    # and the same as the plain model (+ the FMU's step counter)
    assert got == plain


@pytest.mark.parametrize("block", list(BLOCKS))
def test_each_fmu_reproduces_its_reference_result(fmu_dir, block):
    path = BLOCKS[block].reference_csv(ROOT / "fmus")
    header, rows = reference.read(path)
    got = reference.run_fmu(fmu_dir / f"{block}.fmu", block, header, rows)
    assert len(got) == len(rows)
    outside = {k: v for k, v in reference.deviations(header, rows, got).items() if v > 0}
    assert not outside, f"{path.name}: outside the band {outside}"
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:  # shipped with the FMU
        assert z.read(f"documentation/{path.name}") == path.read_bytes()


def test_reference_results_are_what_the_plain_models_give_now():
    for block in BLOCKS:
        header, rows = reference.read(BLOCKS[block].reference_csv(ROOT / "fmus"))
        h2, rows2 = reference.run_plain(block)
        assert h2 == header
        assert max(reference.deviations(header, rows, rows2).values()) <= 0, block


def test_reference_band_catches_a_change():
    header, rows = reference.read(BLOCKS["Plant"].reference_csv(ROOT / "fmus"))
    bent = [r[:] for r in rows]
    c = header.index("z")
    bent[200][c] *= 1.0 + 1e-6
    assert reference.deviations(header, rows, bent)["z"] > 0


def test_a_plant_fact_changed_alone_is_said(system_ssp, tmp_path, capsys):
    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path),
                   "--stop-time", "0.01", "--no-plot", "--quiet", "--set", "Plant.a=0.6"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "Plant.a = 0.6 changes the plant only; Controller.a_model" in err
    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path),
                   "--stop-time", "0.01", "--no-plot", "--quiet", "--set", "Plant.a=0.6",
                   "--set", "Controller.a_model=0.6"])
    assert rc == 0 and "changes the plant only" not in capsys.readouterr().err


@pytest.mark.parametrize("engine", ["internal", pytest.param("ecos", marks=pytest.mark.engines)])
def test_one_reading_of_the_ssp_per_run(system_ssp, tmp_path, monkeypatch, engine):
    reads = []
    real = ssp.read

    def counting(path, *a, **k):
        reads.append(str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(ssp, "read", counting)
    rc = cli.main(["run", "lift", "--ssp", str(system_ssp), "--out", str(tmp_path),
                   "--stop-time", "0.002", "--no-plot", "--quiet", "--engine", engine])
    assert rc == 0
    assert reads.count(str(system_ssp)) == 1, reads


def test_fmu_errors_carry_the_fmi_status(fmu_dir):
    inst = Fmu(fmu_dir / "Plant.fmu").instantiate("bad", logging=True)
    try:
        with pytest.raises(FmuError) as err:
            inst.setup(start_values={"M": -5.0})
        assert err.value.status == 3  # fmi2Error, from FMPy's exception, not its text
        assert "M = -5.0" in str(err.value)
        n = len(inst.messages)
        inst.log_tail()
        assert len(inst.messages) == n  # reading the log changes nothing
    finally:
        inst.free()


def test_every_block_has_an_fmu_spec_with_its_documentation():
    for spec in specs(ROOT / "fmus"):
        names = {p.name for p in spec.documentation}
        assert names == {"readme.md", f"{spec.name}_ref.csv"}
