"""Denoising of path-traced PNGs (OIDN with Mitsuba's albedo and normal AOVs): less noise in the PNG, the EXR untouched."""

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main

pytest.importorskip("pyoidn")
pytest.importorskip("PyOpenColorIO")

#: Few samples, so the noise is large and the denoiser's effect unmistakable; a 32x32 film keeps it fast.
NOISY_SPP, CLEAN_SPP, SIZE = 2, 256, 32


#: A diffuse sphere on a floor under a uniform sky: at 2 spp its soft shadow and indirect light are grainy.
NOISY_SCENE = """<scene version="3.0.0">
    <default name="spp" value="2"/>
    <integrator type="path"><integer name="max_depth" value="4"/></integrator>
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 1, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="32"/></film>
    </sensor>
    <emitter type="constant"><rgb name="radiance" value="1"/></emitter>
    <shape type="sphere"><bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.4, 0.2"/></bsdf></shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="4"/><translate y="-1"/></transform>
        <bsdf type="diffuse"/>
    </shape>
</scene>
"""


@pytest.fixture
def noisy_scene(tmp_path):
    path = tmp_path / "noisy.xml"
    path.write_text(NOISY_SCENE)
    return path


def _error(png, clean):
    return float(np.abs(io.read_image(png) - io.read_image(clean)).mean())


def test_denoise_brings_a_noisy_png_closer_to_a_converged_one(noisy_scene, tmp_path):
    """--denoise that did nothing (or denoised the wrong buffer) leaves the 2-spp PNG as far from the 256-spp one
    as without it; the negative control is the same render without --denoise."""
    scene = noisy_scene
    noisy, denoised, clean = (tmp_path / f"{n}.png" for n in ("noisy", "denoised", "clean"))
    assert main(["render", str(scene), "-o", str(noisy)]) == 0
    assert main(["render", str(scene), "-o", str(denoised), "--denoise"]) == 0
    assert main(["render", str(scene), "-o", str(clean), "--spp", str(CLEAN_SPP)]) == 0
    # measured here: 0.76 of the noisy error at 32x32 (OIDN gains more on larger images); no effect is 1.0
    assert _error(denoised, clean) < 0.85 * _error(noisy, clean)


def test_denoise_never_touches_an_exr(tiny_scene, tmp_path):
    """EXRs are data: with --denoise the EXR must be the raw estimate, bit for bit."""
    scene = tiny_scene(spp=NOISY_SPP, res_x=SIZE, res_y=SIZE)
    raw, flagged = tmp_path / "raw.exr", tmp_path / "flagged.exr"
    assert main(["render", str(scene), "-o", str(raw)]) == 0
    assert main(["render", str(scene), "-o", str(flagged), "--denoise"]) == 0
    assert np.array_equal(io.read_image(raw), io.read_image(flagged))


def test_aux_buffers_are_finite_and_metal_albedo_is_one(tmp_path):
    """Mitsuba's albedo AOV is 0 on a conductor; passed as is, OIDN treats the metal as black."""
    import mitsuba as mi

    import mitsuba_shade
    from mitsuba_shade import denoise

    mitsuba_shade.set_variant("llvm_ad_rgb")
    scene = mi.load_dict({"type": "scene", "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8,
                                                                                          "height": 8}},
                          "sphere": {"type": "sphere", "center": [0, 0, 3], "radius": 2,
                                     "bsdf": {"type": "roughconductor"}}})
    albedo, normal = denoise.render_aux(scene, spp=4)
    assert np.isfinite(albedo).all() and np.isfinite(normal).all()
    assert albedo[4, 4].tolist() == [1.0, 1.0, 1.0] and np.linalg.norm(normal[4, 4]) > 0.9


def test_without_pyoidn_denoise_is_refused_in_one_line(tiny_scene, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pyoidn", None)
    out = tmp_path / "o.png"
    assert main(["render", str(tiny_scene()), "-o", str(out), "--denoise"]) == 2
    err = capsys.readouterr().err
    assert "mitsuba-shade[denoise]" in err and "Traceback" not in err and not out.exists()
