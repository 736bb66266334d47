"""The environments that light the pictures: Mitsuba's sunsky turned to the project's Y-up scenes."""

from pathlib import Path

import numpy as np
import pytest

import mitsuba_shade

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def _radiance(emitter, direction):
    """The emitter's radiance seen looking along world ``direction``."""
    import mitsuba as mi

    d = np.asarray(direction, dtype=float)
    si = mi.SurfaceInteraction3f()
    si.wi = -mi.Vector3f(*(d / np.linalg.norm(d)).tolist())
    return np.asarray(emitter.eval(si), dtype=float).reshape(-1)[:3]


@pytest.fixture(scope="module")
def scalar():
    import mitsuba as mi

    mitsuba_shade.set_variant("llvm_ad_rgb")  # the suite's variant
    return mi


def _xml_sunsky(mi):
    scene = mi.load_string(f"""<scene version="3.0.0">
        <default name="env_scale" value="1"/>
        <include filename="{SCENES / 'environments' / 'sunsky.xml'}"/>
    </scene>""")
    return scene.emitters()[0]


def test_sunsky_sky_is_above_the_y_up_horizon(scalar):
    """The bug: Mitsuba's sky model is Z-up, the scenes Y-up; unturned, the sky behind the objects (just above
    the horizon, looking along -z) was black and the ground below the floor (-y) was lit. Both the Python
    emitter and the scenes' XML include must light the upper hemisphere only; the negative control is the
    unturned emitter, which shows the bug."""
    from mitsuba_shade import environment

    mi = scalar
    emitters = [mi.load_dict(environment.environment_emitter("sunsky", 1.0)), _xml_sunsky(mi)]
    for emitter in emitters:
        behind_objects = _radiance(emitter, [0, 0.1, -1])
        assert behind_objects.min() > 0.05  # measured ~0.12-0.23 (blue-white horizon)
        assert _radiance(emitter, [0, 1, 0]).min() > 0.01  # the zenith: a deeper blue, but lit
        assert _radiance(emitter, [0, -1, 0]).max() == 0  # no sky under the floor
        assert _radiance(emitter, environment.SUN_DIRECTION).min() > 1e3  # the sun where the scenes put it
    spec = environment.environment_emitter("sunsky", 1.0)
    del spec["to_world"]
    unturned = mi.load_dict(spec)
    assert _radiance(unturned, [0, 0.1, -1]).max() == 0 and _radiance(unturned, [0, -1, 0]).min() > 0.05


@pytest.mark.parametrize("kind", ["studio", "sunsky"])
def test_lobes_sphere_of_a_metal_reflects_the_environment(kind):
    """The lobes figure's and fit report's sphere (measure.lobes.sphere_image): under its one directional
    light a copper sphere is a black ball with one highlight; with the environment (the default, studio)
    most of the disc is lit and copper-coloured. Negative control: environment none."""
    import mitsuba as mi

    from mitsuba_shade.measure import lobes

    mitsuba_shade.set_variant("llvm_ad_rgb")
    res = 64
    bsdf = mi.load_dict({"type": "roughconductor", "material": "Cu", "alpha": 0.1})
    yy, xx = np.mgrid[0:res, 0:res] + 0.5 - res / 2
    disc = np.hypot(xx, yy) < 0.3 * res  # inside the silhouette (radius 0.71 of the half width: 22.7 px)
    lit = lobes.sphere_image(bsdf, res, environment=kind)[disc]
    dark = lobes.sphere_image(bsdf, res, environment="none")[disc]
    # sunsky has no ground (black below its horizon): only the upper part of the disc reflects its sky
    assert (lit.mean(axis=1) > 0.005).mean() > (0.9 if kind == "studio" else 0.4)
    assert (dark.mean(axis=1) > 0.005).mean() < 0.3
    if kind == "studio":
        assert lit[:, 0].mean() > 1.2 * lit[:, 2].mean()  # copper, not grey
    with pytest.raises(ValueError, match="not one of"):
        lobes.sphere_image(bsdf, res, environment="cave")
