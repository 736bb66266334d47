"""Denoising of path-traced PNGs (OIDN with Mitsuba's albedo and normal AOVs): less noise in the PNG, the EXR untouched."""

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main

pytest.importorskip("pyoidn")
pytest.importorskip("PyOpenColorIO")

#: Few samples, so the noise is large and the denoiser's effect unmistakable; a 32x32 film keeps it fast.
NOISY_SPP, CLEAN_SPP, SIZE = 2, 256, 32
#: OIDN needs some context around each pixel: below ~48x48 a border-dominated film hides its gain.
DENOISE_SIZE = 64
#: Converged enough that its own noise (~1/16 of the 2-spp noise) does not hide the denoiser's gain.
REFERENCE_SPP = 512
#: Denoised error / noisy error must be below this. Measured here: 0.22 through the box-filtered picture sensor;
#: 0.85 when the colour went through the scene's gaussian film (correlated noise OIDN keeps as texture); 1.0 = no effect.
GAIN = 0.3


#: A diffuse sphere on a floor under a uniform sky: at 2 spp its soft shadow and indirect light are grainy.
NOISY_SCENE = """<scene version="3.0.0">
    <default name="spp" value="2"/>
    <default name="size" value="32"/>
    <integrator type="path"><integer name="max_depth" value="4"/></integrator>
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 1, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm"><integer name="width" value="$size"/><integer name="height" value="$size"/></film>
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


def _mean_error(a, b) -> float:
    return float(np.abs(np.asarray(a, dtype=np.float64) - b).mean())


@pytest.fixture(scope="module")
def denoise_case():
    """The noisy scene at DENOISE_SIZE, its picture sensor and a REFERENCE_SPP render through that sensor."""
    import mitsuba as mi

    import mitsuba_shade
    from mitsuba_shade import denoise

    mitsuba_shade.set_variant("llvm_ad_rgb")
    scene = mi.load_string(NOISY_SCENE, size=str(DENOISE_SIZE))
    sensor = denoise.picture_sensor(scene)
    return scene, sensor, io.render(scene, spp=REFERENCE_SPP, seed=99, sensor=sensor)[..., :3]


def test_denoised_error_is_a_fraction_of_the_noisy_error(denoise_case):
    """The bug: the colour reached OIDN through the scene's gaussian film (radius 2 px), whose correlated grain
    OIDN keeps, so denoising cut the error only to 0.85 of the noisy one. Through the box-filtered picture
    sensor the denoised error must fall below GAIN of the noisy one."""
    from mitsuba_shade import denoise

    scene, sensor, reference = denoise_case
    noisy = io.render(scene, spp=NOISY_SPP, seed=1, sensor=sensor)[..., :3]
    denoised = denoise.denoise_render(scene, noisy, seed=1, sensor=sensor)
    assert _mean_error(denoised, reference) < GAIN * _mean_error(noisy, reference)


def test_negative_control_gaussian_film_noise_survives_oidn(denoise_case):
    """The cause, kept visible: the same 2-spp render through the scene's own gaussian film, denoised the same
    way, stays far above GAIN (its reference: the converged gaussian render). If this ever passes the GAIN bar,
    the box-filter detour is no longer needed and the module's explanation is stale."""
    from mitsuba_shade import denoise

    scene, _, _ = denoise_case
    film_sensor = scene.sensors()[0]
    assert film_sensor.film().rfilter().radius() > 0.5  # the scene really has a wide filter
    reference = io.render(scene, spp=REFERENCE_SPP, seed=99)[..., :3]
    noisy = io.render(scene, spp=NOISY_SPP, seed=1)[..., :3]
    denoised = denoise.denoise_render(scene, noisy, seed=1, sensor=film_sensor)
    assert _mean_error(denoised, reference) > 2 * GAIN * _mean_error(noisy, reference)


def test_picture_sensor_sees_what_the_scene_sensor_sees(denoise_case):
    """A copy with a wrong transform, field of view or size would denoise another picture: converged renders
    through both sensors agree up to the filter's blur; the copy's film has a box filter, and a scene that
    already has one keeps its own sensor."""
    import mitsuba as mi

    from mitsuba_shade import denoise

    scene, sensor, reference = denoise_case
    assert sensor is not scene.sensors()[0] and sensor.film().rfilter().radius() <= 0.5
    assert tuple(sensor.film().size()) == tuple(scene.sensors()[0].film().size())
    wide = io.render(scene, spp=REFERENCE_SPP, seed=99)[..., :3]
    assert _mean_error(wide, reference) < 0.1 * float(reference.mean())  # measured 0.02; a 1-px shift gives ~0.1
    mirrored = reference[::-1]  # negative control: the picture upside down (the scene is left-right symmetric)
    assert _mean_error(wide, mirrored) > 3 * _mean_error(wide, reference)
    boxed = mi.load_string(NOISY_SCENE.replace('<integer name="height" value="$size"/>',
                                               '<integer name="height" value="$size"/><rfilter type="box"/>'))
    assert denoise.picture_sensor(boxed) is boxed.sensors()[0]


def test_denoise_brings_a_noisy_png_closer_to_a_converged_one(noisy_scene, tmp_path):
    """End to end: `render --denoise` must route the colour through the picture sensor and write the denoised
    buffer; the negative control is the same render without --denoise (gaussian film, 2 spp)."""
    scene = noisy_scene
    noisy, denoised, clean = (tmp_path / f"{n}.png" for n in ("noisy", "denoised", "clean"))
    size = ["-D", f"size={DENOISE_SIZE}"]
    assert main(["render", str(scene), "-o", str(noisy), *size]) == 0
    assert main(["render", str(scene), "-o", str(denoised), "--denoise", *size]) == 0
    assert main(["render", str(scene), "-o", str(clean), "--spp", str(REFERENCE_SPP), *size]) == 0
    # measured here: 0.38 (0.85 before the box-filtered picture sensor; no effect is 1.0)
    assert _error(denoised, clean) < 0.5 * _error(noisy, clean)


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
