"""Shared test set-up.

``mitsuba_shade`` is imported first: it chooses the LLVM library, which must
happen before ``drjit`` is imported anywhere.

Every test runs in a Mitsuba variant set by the one autouse fixture
:func:`variant` below, never at module import (modules would then switch the
variant under each other's feet, depending on collection order):

* by default ``llvm_ad_rgb``;
* ``@pytest.mark.variant("scalar_rgb")`` runs a test (or, as ``pytestmark``, a
  module) in another variant;
* ``@pytest.mark.parametrize("variant", [...], indirect=True)`` runs it in
  several; the test receives the variant's name as its ``variant`` argument.

The fixture sets the variant before the test and again after it, so a test
that switches variants itself cannot leak its choice into the next one.
"""

import os

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit: it picks libLLVM)
import mitsuba as mi
import pytest

#: The variant of every test that does not ask for another.
DEFAULT_VARIANT = "llvm_ad_rgb"


def pytest_configure(config):
    # No on-disk cache of fitted phongs (raster.fallback) for the suite and the commands it runs: every test
    # fits for itself and nothing is written outside tmp_path; a test of the cache sets its own folder.
    os.environ["MITSUBA_SHADE_CACHE_DIR"] = ""
    config.addinivalue_line("markers", "variant(name): run the test in Mitsuba variant NAME "
                                       f"(default {DEFAULT_VARIANT})")


@pytest.fixture(autouse=True)
def variant(request):
    """The name of the Mitsuba variant this test runs in (already active)."""
    name = getattr(request, "param", None)
    if name is None:
        marker = request.node.get_closest_marker("variant")
        name = marker.args[0] if marker else DEFAULT_VARIANT
    mi.set_variant(name)
    yield name
    mi.set_variant(DEFAULT_VARIANT)


#: A tiny path-traced scene for the command-line tests, its knobs as
#: ``$``-parameters so that tests can also set them with ``-D``.
TINY_SCENE = """<scene version="3.0.0">
    <default name="spp" value="{spp}"/>
    <default name="res_x" value="{res_x}"/>
    <default name="res_y" value="{res_y}"/>
    <default name="exponent" value="{exponent}"/>
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm"><integer name="width" value="$res_x"/><integer name="height" value="$res_y"/></film>
    </sensor>
    <emitter type="point"><point name="position" x="2" y="2" z="3"/><rgb name="intensity" value="20"/></emitter>
    <shape type="sphere">
        <bsdf type="phong"><float name="exponent" value="$exponent"/></bsdf>
    </shape>
</scene>
"""


@pytest.fixture
def tiny_scene(tmp_path):
    """``tiny_scene(**defaults) -> Path``: writes :data:`TINY_SCENE` into ``tmp_path``.

    ``defaults`` override the ``$``-parameters' defaults: spp 2, res_x 16,
    res_y 16, exponent 20.
    """
    def write(name="tiny.xml", **defaults):
        values = {"spp": 2, "res_x": 16, "res_y": 16, "exponent": 20, **defaults}
        path = tmp_path / name
        path.write_text(TINY_SCENE.format(**values))
        return path

    return write
