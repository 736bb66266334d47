"""BRDF lobe plots (`mitsuba-shade lobes`)."""

import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main
from mitsuba_shade.compare import lobes


def test_parse_bsdf_spec():
    assert lobes.parse_bsdf_spec("phong:exponent=30,lobe=mirror,sample_visible=false,bands=4") == {
        "type": "phong", "exponent": 30.0, "lobe": "mirror", "sample_visible": False, "bands": 4}
    assert lobes.parse_bsdf_spec("diffuse") == {"type": "diffuse"}
    for bad in ["", ":alpha=1", "phong:exponent"]:
        with pytest.raises(io.InputError):
            lobes.parse_bsdf_spec(bad)


def test_curves_follow_the_formulas():
    mi.set_variant("llvm_ad_rgb")
    bsdfs = {"lambert": mi.load_dict({"type": "phong", "specular_reflectance": 0.0, "diffuse_reflectance": 0.5}),
             "mirror": mi.load_dict({"type": "phong", "lobe": "mirror", "exponent": 10.0,
                                     "diffuse_reflectance": 0.0, "specular_reflectance": 1.0})}
    theta_o, curves = lobes.lobe_curves(bsdfs, [0, 40], samples=181)
    expected = 0.5 / np.pi * np.cos(np.radians(theta_o))
    assert np.allclose(curves["lambert"][0], expected, atol=1e-6)
    # The mirror lobe's f peaks at the mirror direction, theta_o = +theta_i; its
    # f cos peaks a little closer to the normal.
    inside = np.abs(theta_o) < 89
    f = curves["mirror"][1][inside] / np.cos(np.radians(theta_o[inside]))
    assert theta_o[inside][np.argmax(f)] == pytest.approx(40, abs=1.0)
    assert 30 < theta_o[np.argmax(curves["mirror"][1])] < 40
    assert np.allclose(curves["mirror"][0], curves["mirror"][0][::-1], atol=1e-5)  # symmetric at normal incidence


def test_cli_writes_a_figure_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "lobes.png"
    args = ["lobes", "phong:exponent=30", "roughplastic:alpha=0.25", "-o", str(out), "--theta", "0,45"]
    assert main(args) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
    before = out.read_bytes()
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before


@pytest.mark.parametrize("args, message", [
    (["lobes", "phong:exponent=-1"], "exponent"),
    (["lobes", "nosuchbsdf"], "could not load BSDF"),
    (["lobes", "phong", "--theta", "0,95"], "[0, 90)"),
    (["lobes", "phong", "--theta", "a"], "comma-separated"),
])
def test_cli_bad_input(args, message, tmp_path, capsys):
    assert main(args + ["-o", str(tmp_path / "x.png")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
