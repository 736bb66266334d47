"""The pytest plugin (entry point ``pytest11`` ``mitsuba_shade``) on a small
third-party project run by ``pytester``: its own BSDF file and scene, outside
the package. A missing reference fails naming the command; --force-regen writes
the references (beside the test module) and the next run passes, in every
variant this machine runs (scalar and spectral among them); a perturbed
parameter fails and writes the obtained/reference/difference/p-value pictures."""

import re
import shutil
from pathlib import Path

import pytest

# In-process pytester drops the modules a run imports afterwards; modules with C
# extensions (NumPy, Mitsuba) cannot be imported twice, so they are imported here, first.
import mitsuba_shade.compare.regress  # noqa: F401
import mitsuba_shade.testing  # noqa: F401
from mitsuba_shade import pytest_plugin

pytest_plugins = ["pytester"]

#: A user's BSDF, written against Mitsuba's plain API; registered per variant by the test.
USER_BSDF = '''
import drjit as dr
import mitsuba as mi


def register():
    class MyLambert(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.reflectance = props.get("reflectance", 0.5)
            self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [self.m_flags]

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (bs.pdf > 0)
            return bs, dr.select(ok, mi.Spectrum(self.reflectance), 0.0)

        def eval(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            return dr.select(ok, mi.Spectrum(self.reflectance * dr.inv_pi * mi.Frame3f.cos_theta(wo)), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            return dr.select(ok, dr.inv_pi * mi.Frame3f.cos_theta(wo), 0.0)

        def to_string(self):
            return "MyLambert[]"

    mi.register_bsdf("my_lambert", lambda props: MyLambert(props))
'''

SCENE = '''<scene version="3.0.0">
    <default name="reflectance" value="0.5"/>
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="8"/></sampler>
        <film type="hdrfilm"><integer name="width" value="16"/><integer name="height" value="16"/></film>
    </sensor>
    <emitter type="point"><point name="position" x="2" y="2" z="3"/><rgb name="intensity" value="20"/></emitter>
    <emitter type="constant"><rgb name="radiance" value="0.2"/></emitter>
    <shape type="sphere"><bsdf type="my_lambert"><float name="reflectance" value="$reflectance"/></bsdf></shape>
</scene>
'''

#: The third-party test module; REFLECTANCE is the parameter the test perturbs.
TEST_MODULE = '''
from pathlib import Path

import mitsuba as mi

import my_bsdf

REFLECTANCE = "{reflectance}"


def test_sphere(mitsuba_variant, render_regression):
    my_bsdf.register()
    scene = mi.load_file(str(Path(__file__).parent / "scene.xml"), reflectance=REFLECTANCE)
    render_regression.check(scene, spp=16, batches=8)
'''


@pytest.fixture
def project(pytester):
    pytester.makepyfile(my_bsdf=USER_BSDF)
    (pytester.path / "scene.xml").write_text(SCENE)
    pytester.syspathinsert()
    return pytester


def _run(pytester, *args):
    # The rewritten module's cached bytecode is keyed on mtime and size: an edit of the
    # same size within a second would run the old code.
    shutil.rmtree(pytester.path / "__pycache__", ignore_errors=True)
    return pytester.runpytest("-p", "no:cacheprovider", "-q", *args)


def test_regen_then_pass_then_a_perturbed_parameter_fails(project):
    variants = pytest_plugin.runnable_variants()
    assert {"scalar_rgb", "llvm_ad_rgb"} <= set(variants)  # what this machine has: scalar and JIT
    project.makepyfile(test_render=TEST_MODULE.format(reflectance=0.5))

    missing = _run(project)
    missing.assert_outcomes(failed=len(variants))
    assert "--force-regen" in missing.stdout.str() and "no reference" in missing.stdout.str()

    regen = _run(project, "--force-regen")
    regen.assert_outcomes(failed=len(variants))  # pytest-regressions' convention: regenerating fails once
    written = sorted(p.name for p in (project.path / "test_render").iterdir())
    assert written == sorted(f"test_sphere_{v}_.exr" for v in variants)

    _run(project).assert_outcomes(passed=len(variants))

    # 0.5 -> 0.8: the sphere 60% brighter, far beyond 16 spp of noise (0.6 fails in only a few pixels). Negative control of the pass above.
    project.makepyfile(test_render=TEST_MODULE.format(reflectance=0.8))
    perturbed = _run(project)
    perturbed.assert_outcomes(failed=len(variants))
    text = perturbed.stdout.str()
    assert "beyond noise" in text
    for kind in ("obtained", "reference", "difference", "p_value"):
        named = set(re.findall(rf"{kind}: (\S+\.{kind}\.exr)", text))
        assert len(named) == len(variants), kind
        assert all(Path(p).is_file() and Path(p).with_suffix(".png").is_file() for p in named), named
