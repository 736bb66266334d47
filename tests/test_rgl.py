"""RGL ``.bsdf`` files: the writer against Mitsuba's own reader and renderer, the checker, the commands.

Grouped by property: the container (Mitsuba's tensor_io reads what we write),
match-the-source (eval on random pairs, albedo), the render-equality test of
``regress`` with a perturbed-source control, sampling (chi-square, weight =
eval/pdf) with a wrong-pdf control, bad files (one line naming file and
field), variants, and the commands.
"""

import json
import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import rgl
from mitsuba_shade.cli import main
from mitsuba_shade.compare import bsdf_checks, regress
from mitsuba_shade.compare.verify import Sizes

#: The source of most tests: a gold roughconductor broad enough for 16 theta_i slices and a 32-node
#: sample square, and coloured, so a channel mix-up in the rgb field shows.
SOURCE = {"type": "roughconductor", "alpha": 0.3, "material": "Au"}
#: Measured on the default resolution (1.5% L1 on eval over 100k pairs): the bound leaves room for the
#: LLVM version's float rounding, not for a wrong field (a swapped axis or a lost jacobian gives > 30%).
L1_BOUND = 0.03
#: The chi-square test's samples and histogram rows: the 0.3 lobe is broad, so 51 rows resolve it, and at 200k
#: samples the (1 + 0.5 cos) tilt of the control is rejected with p ~ 0 (1M samples, 101 rows: the verify command's).
CHI2_SAMPLES, CHI2_RES = 200_000, 51
#: Sampled directions of the weight = eval/pdf check: a Jacobian or pdf bug is wrong at every sample.
WEIGHT_SAMPLES = 20_000
#: The render comparison: 8 batches of 16 spp at 48 x 48 (about 4 s per image here).
BATCHES, SPP, SIZE = 8, 16, 48


@pytest.fixture(scope="module")
def gold(tmp_path_factory):
    import mitsuba_shade

    mitsuba_shade.set_variant("llvm_ad_rgb")
    path = tmp_path_factory.mktemp("rgl") / "gold.bsdf"
    return rgl.tabulate(mi.load_dict(SOURCE), path, description="gold test")


def _measured(path):
    return mi.load_dict({"type": "measured", "filename": str(path)})


# ---------------------------------------------------------------------------
# the container


def test_mitsubas_own_tensor_reader_reads_our_file(gold):
    """Catches a header layout that only our reader accepts (field order, offsets, dtype codes)."""
    from mitsuba.python import tensor_io

    theirs = tensor_io.read(str(gold))
    ours = rgl.read(gold).fields
    assert set(theirs) == set(ours) == set(rgl.COMMON_FIELDS) | {"rgb"}
    for name in ours:
        assert theirs[name].dtype == ours[name].dtype and np.array_equal(theirs[name], ours[name]), name
    assert bytes(ours["description"]).decode() == "gold test"
    assert ours["jacobian"].tolist() == [1]


def test_write_read_round_trip_keeps_every_array(tmp_path):
    """Catches padding or offsets that shift a field's data (odd sizes, uint8 between float32 fields)."""
    fields = {"a": np.arange(7, dtype=np.uint8), "b": np.linspace(0, 1, 15, dtype=np.float32).reshape(3, 5),
              "c": "text é"}
    rgl.write(tmp_path / "x.bsdf", fields)
    back = rgl._read_fields(tmp_path / "x.bsdf")
    assert np.array_equal(back["a"], fields["a"]) and np.array_equal(back["b"], fields["b"])
    assert bytes(back["c"]).decode() == "text é"


# ---------------------------------------------------------------------------
# match the source, in Mitsuba's own measured plugin


def test_measured_plugin_reproduces_the_source(gold):
    """Mitsuba's ``measured`` on the file evaluates as the source: catches a wrong parameterisation, a
    swapped grid axis, a missing jacobian factor or channel order; control: a file of another alpha."""
    error = rgl.tabulation_error(mi.load_dict(SOURCE), _measured(gold))
    assert error["l1"] < L1_BOUND, error
    assert abs(error["albedo_ratio"] - 1) < 0.01, error
    other = rgl.tabulation_error(mi.load_dict({**SOURCE, "alpha": 0.45}), _measured(gold))
    assert other["l1"] > 5 * L1_BOUND, other


def test_albedo_against_theta_i_matches_the_source(gold):
    """The albedo table of ``rgl info`` is the source's within 1% (grazing included, to 85 degrees)."""
    ours = np.array(list(rgl.info(rgl.read(gold))["albedo"].values()))
    source = rgl.directional_albedo(mi.load_dict(SOURCE))
    assert ours.shape == (len(rgl.ALBEDO_THETA_DEG), 3)
    assert np.abs(ours / source - 1).max() < 0.01, (ours, source)


def _render_stats(bsdf, seed):
    scene = mi.load_dict(bsdf_checks.sphere_scene(bsdf, width=SIZE, height=SIZE, spp=SPP))
    images = np.stack([bsdf_checks.render_array(scene, seed=seed + regress.SEED_STRIDE * b)[..., :3]
                       for b in range(BATCHES)])
    return images.mean(axis=0), images.var(axis=0, ddof=1)


def test_render_of_the_file_equals_the_render_of_the_source(gold):
    """``regress``'s statistical test: the sphere scene with ``measured`` on the file renders as with the
    source (0 failing pixel-channels seen); control: a source with alpha 0.42 instead of 0.3 is found
    (66 failing of 17 allowed seen), so the test has the power to see a change of that size."""
    reference = _render_stats(SOURCE, seed=0)

    def failing(bsdf, seed):
        mean, var = _render_stats(bsdf, seed)
        return regress.pixels_off(regress.welch_p_values(mean, var, BATCHES, reference[0], reference[1], BATCHES))

    off, allowed = failing({"type": "measured", "filename": str(gold)}, seed=50_000)
    assert off <= allowed, (off, allowed)
    off, allowed = failing({**SOURCE, "alpha": 0.42}, seed=90_000)
    assert off > allowed, (off, allowed)


# ---------------------------------------------------------------------------
# sampling, as `verify measured:filename=FILE` checks it


@pytest.mark.parametrize("theta_deg", [0])
def test_sampling_chi_square_and_weight(gold, theta_deg):
    """The file's warps give a sampler consistent with its pdf (chi-square) and weight = eval/pdf;
    control: the chi-square rejects a pdf tilted by (1 + 0.5 cos theta_o). (The other incident angles,
    grazing included, are the verify command's, in the CLI test below.)"""
    bsdf = _measured(gold)
    wi = bsdf_checks.spherical_to_vector(math.radians(theta_deg))
    passed, p_value, _ = bsdf_checks.chi2_sampling(bsdf, wi, sample_count=CHI2_SAMPLES, res=CHI2_RES)
    assert passed, p_value
    weight_error, pdf_error, valid = bsdf_checks.sampling_consistency(bsdf, wi, n=WEIGHT_SAMPLES)
    assert valid > 0.8 * WEIGHT_SAMPLES and weight_error < 1e-3 and pdf_error < 1e-3, (weight_error, pdf_error, valid)
    ctx = mi.BSDFContext()

    def tilted(wo):
        si = bsdf_checks.local_interaction(wi, dr.width(wo))
        return bsdf.pdf(ctx, si, wo) * (1 + 0.5 * wo.z)

    if theta_deg == 0:
        assert not bsdf_checks.chi2_sampling(bsdf, wi, pdf_func=tilted, sample_count=CHI2_SAMPLES, res=CHI2_RES)[0]


# ---------------------------------------------------------------------------
# anisotropic and spectral sources


def test_anisotropic_source_gets_an_anisotropic_file(tmp_path):
    """An alpha_u != alpha_v source is detected and tabulated over phi_i; control: forcing an isotropic
    tabulation of it loses the anisotropy (a several times larger error)."""
    source = mi.load_dict({"type": "roughconductor", "alpha_u": 0.15, "alpha_v": 0.4})
    assert not rgl.is_isotropic(source) and rgl.is_isotropic(mi.load_dict(SOURCE))
    small = rgl.Resolution(theta_i=8, phi_i=9, sample=24, vndf=32, ndf=32)
    aniso = rgl.tabulate(source, tmp_path / "aniso.bsdf", resolution=small)
    assert not rgl.read(aniso).isotropic
    iso = rgl.tabulate(source, tmp_path / "iso.bsdf", resolution=small, isotropic=True)
    good = rgl.tabulation_error(source, _measured(aniso), n=30_000)["l1"]
    bad = rgl.tabulation_error(source, _measured(iso), n=30_000)["l1"]
    assert good < 0.12 and bad > 2 * good, (good, bad)


#: The spectral case, in-process: a coarse grid and three wavelengths (the file's and the evaluation's) keep it
#: to a few kernels; gold's reflectance rises from 400 to 700 nm, so a wavelength order mix-up shows.
SPECTRAL_WAVELENGTHS = (400.0, 550.0, 700.0)
SPECTRAL_RES = rgl.Resolution(theta_i=8, sample=16, vndf=32, ndf=32)
SPECTRAL_QUADRATURE = (64, 64)


@pytest.mark.variant("llvm_ad_spectral")
def test_spectral_file_from_a_spectral_variant(tmp_path):
    """In llvm_ad_spectral the file holds spectra + wavelengths, loads in Mitsuba's spectral measured, and its
    albedo is the source's at each wavelength; control: gold's 400 nm albedo is far below its 700 nm one, so a
    reversed or mixed wavelength axis fails the ratio. The RGB variant refuses the file naming the fix."""
    source = mi.load_dict({"type": "roughconductor", "alpha": 0.4, "material": "Au"})
    out = rgl.tabulate(source, tmp_path / "spec.bsdf", resolution=SPECTRAL_RES, wavelengths=SPECTRAL_WAVELENGTHS)
    f = rgl.read(out)
    assert f.spectral and f.data.shape[2] == len(SPECTRAL_WAVELENGTHS)
    kw = {"quadrature": SPECTRAL_QUADRATURE, "wavelengths": SPECTRAL_WAVELENGTHS}
    ours = rgl.directional_albedo(_measured(out), [0, 45], **kw)
    theirs = rgl.directional_albedo(source, [0, 45], **kw)
    assert np.abs(ours / theirs - 1).max() < 0.02, (ours, theirs)
    assert theirs[0, 0] < 0.6 * theirs[0, -1], theirs  # the control's premise: a strongly coloured spectrum
    assert np.abs(ours[:, ::-1] / theirs - 1).max() > 0.2
    with pytest.raises(rgl.RGLFileError, match="spectral variant.*llvm_ad_spectral"):
        rgl.check_variant(f, "llvm_ad_rgb")


@pytest.mark.parametrize("variant_name", ["llvm_ad_spectral", "llvm_ad_mono", "scalar_mono"])
def test_rgb_file_in_another_variant_is_refused_naming_the_fix(gold, variant_name):
    with pytest.raises(rgl.RGLFileError, match=f"'{gold}'.*RGB variant.*variant .*_ad_rgb"):
        rgl.check_variant(rgl.read(gold), variant_name)


def test_cli_lobes_in_a_spectral_variant_is_one_line(gold, capsys):
    """Through the spec parser (every tool): refused before Mitsuba's own, less helpful, exception."""
    assert main(["lobes", f"measured:filename={gold}", "--variant", "llvm_ad_spectral", "--view", "polar",
                 "-o", str(gold.parent / "never.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "RGB variant" in err and "llvm_ad_rgb" in err
    assert not (gold.parent / "never.png").exists()


# ---------------------------------------------------------------------------
# bad files


def _damaged(path, gold, defect):
    good = rgl.read(gold).fields
    fields = dict(good)
    if defect == "magic":
        path.write_bytes(b"tensor_fil3\0" + gold.read_bytes()[12:])
        return path
    if defect == "truncated":
        path.write_bytes(gold.read_bytes()[:-100])
        return path
    if defect == "header":
        path.write_bytes(gold.read_bytes()[:15])
        return path
    if defect == "missing":
        del fields["sigma"]
    elif defect == "nan":
        fields["rgb"] = good["rgb"].copy()
        fields["rgb"][1, 3, 0, 4, 5] = np.nan
    elif defect == "dimensions":
        fields["luminance"] = good["luminance"][:, :-1]
    elif defect == "rank":
        fields["ndf"] = good["ndf"][None]
    elif defect == "dtype":
        fields["vndf"] = good["vndf"].astype(np.float64)
    elif defect == "negative":
        fields["vndf"] = good["vndf"].copy()
        fields["vndf"][0, 0, 0, 0] = -1
    elif defect == "empty_slice":
        fields["luminance"] = good["luminance"].copy()
        fields["luminance"][1, 2] = 0
    elif defect == "jacobian":
        fields["jacobian"] = np.array([7], np.uint8)
    return rgl.write(path, fields)


DEFECTS = {"magic": "wrong magic", "truncated": "field 'rgb': truncated", "header": "truncated",
           "missing": "field 'sigma' is missing", "nan": "field 'rgb': 1 NaN",
           "dimensions": "field 'luminance' has wrong dimensions", "rank": "field 'ndf' has 3 dimensions",
           "dtype": "field 'vndf' is float64", "negative": "field 'vndf': 1 negative",
           "empty_slice": "field 'luminance': the slice phi_i index 1, theta_i index 2",
           "jacobian": "field 'jacobian'"}


@pytest.mark.parametrize("defect", DEFECTS)
def test_bad_file_is_refused_naming_file_and_field(gold, tmp_path, defect, capsys):
    """Each defect that would crash or mislead Mitsuba's reader is one line naming the file and the
    field, through ``rgl info`` and through any tool's spec (here ``merl tabulate``), which writes nothing."""
    path = _damaged(tmp_path / f"{defect}.bsdf", gold, defect)
    with pytest.raises(rgl.RGLFileError, match=f"'{path}'.*{DEFECTS[defect]}"):
        rgl.read(path)
    assert main(["rgl", "info", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and DEFECTS[defect] in err
    out = tmp_path / "never.binary"
    assert main(["merl", "tabulate", f"measured:filename={path}", "-o", str(out)]) == 2
    assert DEFECTS[defect] in capsys.readouterr().err and not out.exists()


def test_good_file_passes_the_checker_and_missing_file_is_named(gold, tmp_path):
    assert rgl.read(gold).isotropic
    with pytest.raises(rgl.RGLFileError, match="does not exist"):
        rgl.read(tmp_path / "nope.bsdf")


# ---------------------------------------------------------------------------
# the commands


def test_cli_tabulate_info_and_no_overwrite(tmp_path, capsys):
    out = tmp_path / "cu.bsdf"
    assert main(["rgl", "tabulate", "roughconductor:alpha=0.4,material=Cu", "-o", str(out),
                 "--theta-i", "6", "--sample-res", "16"]) == 0
    before = out.read_bytes()
    assert main(["rgl", "tabulate", "diffuse", "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main(["rgl", "info", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["kind"] == "rgb" and summary["fields"]["rgb"]["shape"] == [2, 6, 3, 16, 16]
    red, green, blue = summary["albedo"]["0"]
    assert red > green > blue  # copper
    assert main(["rgl", "tabulate", "diffuse", "-o", str(tmp_path / "x.bsdf"), "--variant", "scalar_rgb"]) == 2
    assert "JIT variant" in capsys.readouterr().err


def test_cli_convert_merl_reports_the_round_trip(tmp_path, capsys):
    """MERL -> RGL: the file reproduces the merl plugin (the printed L1 error, bounded here), and a
    file that is not a MERL table is refused before any work."""
    from mitsuba_shade import merl

    table = merl.tabulate(mi.load_dict({"type": "roughplastic", "alpha": 0.2}), tmp_path / "rp.binary")
    out = tmp_path / "rp.bsdf"
    assert main(["rgl", "convert", str(table), "-o", str(out), "--pairs", "20000"]) == 0
    text = capsys.readouterr().out
    l1 = float(text.split("L1 error ")[1].split("%")[0]) / 100
    assert l1 < 0.08, text  # 4.6% measured: MERL's 1-degree table and RGL's 32-node square both blur the peak
    assert main(["rgl", "convert", str(out), "-o", str(tmp_path / "y.bsdf")]) == 2
    assert "MERL file" in capsys.readouterr().err


USER_PLUGIN = '''
import drjit as dr
import mitsuba as mi


class Halfdiffuse(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def eval(self, ctx, si, wo, active=True):
        ok = (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
        return dr.select(ok, mi.Color3f(0.25, 0.5, 0.75) * mi.Frame3f.cos_theta(wo) / dr.pi, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        return dr.maximum(mi.Frame3f.cos_theta(wo), 0.0) / dr.pi

    def sample(self, ctx, si, s1, s2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(s2)
        bs.pdf = self.pdf(ctx, si, bs.wo)
        bs.eta = 1.0
        return bs, self.eval(ctx, si, bs.wo) / dr.maximum(bs.pdf, 1e-8)

    def to_string(self):
        return "Halfdiffuse[]"


mi.register_bsdf("halfdiffuse", lambda props: Halfdiffuse(props))
'''


def test_cli_tabulate_a_users_plugin_with_load(tmp_path, capsys):
    plugin = tmp_path / "halfdiffuse.py"
    plugin.write_text(USER_PLUGIN)
    out = tmp_path / "user.bsdf"
    assert main(["rgl", "tabulate", "halfdiffuse", "--load", str(plugin), "-o", str(out),
                 "--theta-i", "6", "--sample-res", "16"]) == 0
    albedo = np.array(rgl.info(rgl.read(out))["albedo"]["0"])
    assert np.abs(albedo - [0.25, 0.5, 0.75]).max() < 0.01, albedo
    assert main(["rgl", "tabulate", "halfdiffuse", "--load", str(tmp_path / "none.py"), "-o",
                 str(tmp_path / "z.bsdf")]) == 2
    assert "--load" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# the other tools: verify, scenes (render/regress/raster), the rasterizer's bsdf model


#: verify's sizes in its CLI test: the file's lobe is broad (51 rows resolve it) and the weight check is exact
#: per sample, so these counts see the bugs the command's 1M-sample defaults would.
VERIFY_SIZES = Sizes(pairs=10_000, chi2_samples=100_000, chi2_res=51)
#: ... and its incident angles: normal and grazing (the command's 30 and 60 degrees lie between; each angle
#: costs several seconds of Mitsuba's measured pdf kernels here).
VERIFY_ANGLES_DEG = (0.0, 85.0)


def test_cli_verify_measured_file_passes_chi_square_and_weight(gold, tmp_path, monkeypatch, capsys):
    """``verify measured:filename=FILE`` (spec parser, measured's declaration, the shared harness) passes the
    sampling rows: catches a file whose warps disagree with its pdf. Only those two rows run, at the test sizes
    (the command's 1M-sample battery takes minutes here); control: the same spec in a spectral variant is a
    one-line usage error, exit 2."""
    from mitsuba_shade.compare import verify

    real = verify.check_bsdf

    def sampling_rows(bsdf, checks=None, **options):
        options["sizes"] = VERIFY_SIZES
        return real(bsdf, checks=[c for c in checks if c in ("chi2", "weight")], **options)

    monkeypatch.setattr(verify, "check_bsdf", sampling_rows)
    monkeypatch.setattr(verify, "ANGLES_DEG", VERIFY_ANGLES_DEG)
    out = tmp_path / "verify.json"
    assert main(["verify", f"measured:filename={gold}", "--variant", "llvm_ad_rgb", "--json", str(out)]) == 0
    (report,) = json.loads(out.read_text())["bsdfs"]
    assert {r["check"]: r["status"] for r in report["results"]} == {"chi2": "pass", "weight": "pass"}, report
    capsys.readouterr()
    assert main(["verify", f"measured:filename={gold}", "--variant", "llvm_ad_spectral"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "RGB variant" in err


def _measured_scene(folder, filename):
    path = folder / "measured.xml"
    path.write_text(f"""<scene version="3.0.0">
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film>
    </sensor>
    <emitter type="point"><point name="position" x="2" y="2" z="3"/></emitter>
    <shape type="sphere"><bsdf type="twosided"><bsdf type="measured">
        <string name="filename" value="{filename}"/></bsdf></bsdf></shape>
</scene>""")
    return path


def test_scene_with_a_bad_measured_file_is_refused_before_mitsuba(gold, tmp_path, capsys):
    """A scene's ``measured`` file goes through the RGL checker before Mitsuba reads it (whose reader trusts
    the field sizes): one line naming the scene, the file and the field, from ``io.load_scene`` (render,
    regress, raster) and from ``render``, which writes nothing; control: the good file's scene loads, and
    the RGB file in a spectral variant is refused naming the fix."""
    from mitsuba_shade import io

    assert io.load_scene(_measured_scene(tmp_path, gold))
    bad = _damaged(tmp_path / "bad.bsdf", gold, "dimensions")
    scene = _measured_scene(tmp_path, "bad.bsdf")  # relative: resolved against the scene's folder
    with pytest.raises(io.InputError, match=f"scene '{scene}'.*'{bad}'.*field 'luminance' has wrong dimensions"):
        io.load_scene(scene)
    out = tmp_path / "never.exr"
    assert main(["render", str(scene), "-o", str(out), "--spp", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "field 'luminance'" in err and str(bad) in err and not out.exists()
    mi.set_variant("llvm_ad_spectral")
    with pytest.raises(io.InputError, match="RGB variant.*llvm_ad_rgb"):
        io.load_scene(_measured_scene(tmp_path, gold))


#: The rasterizer comparison: a 64 x 64 point-lit icosphere (Phong frequency), where the lit pixels' L1 must
#: stay within the file's stated tabulation error (L1_BOUND on random pairs).
RASTER_SIZE = 64


def _raster_image(bsdf):
    import trimesh

    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import Mesh, to_mitsuba_mesh

    ico = trimesh.creation.icosphere(subdivisions=3)
    mesh = Mesh(ico.vertices, ico.faces, ico.vertex_normals, name="sphere")
    scene = mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0.5, 1, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": RASTER_SIZE, "height": RASTER_SIZE}},
        "light": {"type": "point", "position": [3, 4, 5], "intensity": {"type": "rgb", "value": [30, 30, 30]}},
        "sphere": to_mitsuba_mesh(mesh, mi.load_dict(bsdf)),
    })
    return raster.render(scene, shading="phong", model="bsdf")


def test_raster_bsdf_model_renders_the_file_as_the_source(gold):
    """The rasterizer's ``bsdf`` model on ``measured`` renders finite, and as the source within the stated
    tabulation error (catches a frame or wi/wo mix-up in the raster path that random pairs cannot see);
    control: the source with alpha 0.45 is found more than twice the bound away."""
    ours = _raster_image({"type": "measured", "filename": str(gold)})
    source = _raster_image(SOURCE)
    other = _raster_image({**SOURCE, "alpha": 0.45})
    assert np.isfinite(ours).all() and source.sum() > 0
    l1 = float(np.abs(ours - source).sum() / source.sum())
    assert l1 < L1_BOUND, l1
    assert float(np.abs(other - source).sum() / source.sum()) > 2 * L1_BOUND
