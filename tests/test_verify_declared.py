"""verify's battery is read from the plugins' declarations (``DECLARATION.verification``):
every plugin the registry finds has rows, ward among them; a declared pairing that is wrong
fails its row (negative controls); claims come from the declared capabilities; BSDF arguments
are checked against the declaration before any work."""

import mitsuba as mi
import pytest

import mitsuba_shade  # noqa: F401
from mitsuba_shade import _registry, cli
from mitsuba_shade import declaration as d
from mitsuba_shade.compare import verify


def test_every_registered_plugin_has_battery_rows_and_a_plugin_choice(capsys):
    """Catches a battery or a --plugin list that names plugins by hand: a new plugin file
    (ward) must appear in both with no other edit."""
    assert {c.plugin for c in verify.all_checks()} == set(_registry.PLUGINS) >= {"ward"}
    assert cli.main(["verify", "--help"]) == 0
    assert "ward" in capsys.readouterr().out


def test_ward_rows_pass_against_the_float64_formula():
    """ward's declared rows: eval and pdf against compare.references.ward_eval_pdf, the
    sampling battery and the ks = 1 furnace, all passing."""
    mi.set_variant("llvm_ad_rgb")
    rows = verify.run_checks(verify.all_checks(plugins=["ward"]))
    assert len(rows) == 2 and all(r.passed for r in rows), [r.note for r in rows]
    for r in rows:
        assert r.eval_error <= 1e-4 and r.pdf_error <= 1e-4 and r.chi2_p > 0.01 and 0.9 < r.albedo <= 1.001


def test_a_wrongly_declared_formula_fails_its_row():
    """Negative control: ward's pairing with the formula's alpha_u and alpha_v swapped (the
    anisotropic row) is far off, so the formula method can fail."""
    mi.set_variant("llvm_ad_rgb")
    declared = _registry.declaration("ward")
    (entry,) = declared.verification
    swapped = d.replace(entry, configurations=entry.configurations[:1], chi2=False, furnace=False,
                        arguments=("diffuse_reflectance", "specular_reflectance", "alpha_v", "alpha_u"))
    (row,) = verify.run_checks(verify.declared_checks(d.replace(declared, verification=(swapped,))))
    assert not row.passed and row.eval_error > 0.1, row


def test_a_plugin_without_a_declared_pairing_gets_a_sampling_row():
    """A declaration with no verification still gets a row (sampling battery and furnace at
    its defaults), so no plugin is silently left out of the battery."""
    mi.set_variant("llvm_ad_rgb")
    bare = d.replace(_registry.declaration("ward"), verification=())
    (check,) = verify.declared_checks(bare)
    (row,) = verify.run_checks([check])
    assert check.configuration == "defaults" and row.passed and row.chi2_p is not None and row.albedo is not None


def test_claims_come_from_the_declared_capabilities():
    """toon declares neither reciprocity nor energy conservation (its bands and highlight break
    both); ward and the built-in roughplastic declare both; --claims still overrides."""
    mi.set_variant("llvm_ad_rgb")
    assert verify.claims_of(mi.load_dict({"type": "toon"})) == set()
    assert verify.claims_of(mi.load_dict({"type": "ward"})) == {"reciprocal", "energy_conserving"}
    assert verify.claims_of(mi.load_dict({"type": "roughplastic"})) == {"reciprocal", "energy_conserving"}
    assert verify.claims_of(mi.load_dict({"type": "toon"}), claims=["reciprocal"]) == {"reciprocal"}
    # toon with a bright highlight: albedo above 1, reported, not judged
    report = verify.check_bsdf(mi.load_dict({"type": "toon", "specular_reflectance": 1.0, "highlight_size": 0.5}),
                               checks=["energy"], sizes=verify.SMALL)
    row = report.result("energy")
    assert row.status == "info" and row.value > 1, row


@pytest.mark.parametrize("argv", [
    ["verify", "roughplastic:alpha=-1"],
    ["verify", '{"type": "roughplastic", "alpha": -1}'],
    ["verify", '<bsdf type="roughplastic"><float name="alpha" value="-1"/></bsdf>'],
    ["merl", "tabulate", "roughplastic:alpha=-1", "-o", "OUT"],
])
def test_a_built_in_bad_value_is_refused_in_one_line(argv, tmp_path, capsys):
    """Mitsuba accepts roughplastic alpha = -1 (and returns NaN lobes); every BSDF argument is
    checked against the built-in's declaration first: one line, exit 2, nothing written."""
    argv = [str(tmp_path / "t.binary") if a == "OUT" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "roughplastic: parameter 'alpha' is -1" in err
    assert list(tmp_path.iterdir()) == []
