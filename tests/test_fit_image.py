"""``mitsuba-shade fit-image`` and :mod:`mitsuba_shade.fit_image`: recover a material from a path-traced target.

The target is Mitsuba's own render (``direct`` integrator, 128 spp) of a
convex mesh under one point light, with cooktorrance alpha 0.25 and a diffuse
base of (0.6, 0.35, 0.15); every fit starts far from it (alpha 0.08, grey 0.2).
"""

import functools
import json
import math
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

import interrupting  # tests/interrupting.py

from mitsuba_shade import fit_image, io
from mitsuba_shade.cli import main

MESH = Path(__file__).resolve().parents[1] / "scenes" / "meshes" / "icosphere3.ply"
TRUE_ALPHA, TRUE_KD = 0.25, (0.6, 0.35, 0.15)
START_ALPHA, START_KD = 0.08, (0.2, 0.2, 0.2)
KEYS = ["ball.bsdf.alpha.value", "ball.bsdf.diffuse_reflectance.value"]
#: Tolerances of a recovered parameter: absolute, on alpha and on each colour channel.
ALPHA_TOLERANCE, KD_TOLERANCE = 0.015, 0.01
ITERATIONS, LR = 120, 0.05

SCENE = """<scene version="3.0.0">
    <default name="alpha" value="{alpha}"/>
    <default name="kd" value="{kd}"/>
    <default name="intensity" value="15"/>
    <integrator type="direct"/>
    <sensor type="perspective"><float name="fov" value="35"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="16"/></sampler>
        <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="32"/>
            <rfilter type="box"/></film>
    </sensor>
    <emitter type="point" id="light"><point name="position" x="2" y="2" z="3"/>
        <rgb name="intensity" value="$intensity"/></emitter>
    <shape type="ply" id="ball"><string name="filename" value="{mesh}"/>
        <bsdf type="cooktorrance"><float name="alpha" value="$alpha"/><string name="fresnel" value="dielectric"/>
            <rgb name="diffuse_reflectance" value="$kd"/></bsdf>
    </shape>
</scene>
"""


def scene_text(alpha=START_ALPHA, kd=START_KD):
    return SCENE.format(alpha=alpha, kd=", ".join(str(v) for v in kd), mesh=MESH)


@functools.cache
def target_image() -> np.ndarray:
    """Mitsuba's path-traced render of the true material (computed once per session)."""
    scene = mi.load_string(scene_text(TRUE_ALPHA, TRUE_KD))
    return np.asarray(mi.render(scene, spp=128, seed=7))[..., :3].copy()


@pytest.fixture
def files(tmp_path):
    """(scene.xml at the start values, target.exr) in tmp_path."""
    scene = tmp_path / "scene.xml"
    scene.write_text(scene_text())
    target = tmp_path / "target.exr"
    io.write_image(target, target_image())
    return scene, target


def assert_recovered(values):
    (alpha,), kd = values[KEYS[0]], values[KEYS[1]]
    assert abs(alpha - TRUE_ALPHA) <= ALPHA_TOLERANCE, alpha
    assert np.all(np.abs(np.asarray(kd) - TRUE_KD) <= KD_TOLERANCE), kd


@functools.cache
def fitted(renderer):
    scene = mi.load_string(scene_text())
    result = fit_image.fit(scene, target_image(), KEYS, ITERATIONS, LR, renderer=renderer, spp=4)
    return result.values, result.losses


# Catches: gradients of the rasterizer that point the wrong way or are biased (the fit would stop
# elsewhere), the clamp or the per-parameter scale breaking Adam's steps.
def test_raster_fit_recovers_alpha_and_diffuse_colour_from_a_path_traced_target():
    values, losses = fitted("raster")
    assert_recovered(values)
    assert losses[-1] < 0.01 * losses[0]


# Catches: a rasterizer whose optimum differs from the path tracer's (a different BSDF evaluation,
# exposure or geometry): prb, differentiating Mitsuba's own renderer, must land on the same values.
def test_prb_fit_lands_on_the_same_parameters():
    raster, _ = fitted("raster")
    traced, _ = fitted("prb")
    assert_recovered(traced)
    assert abs(raster[KEYS[0]][0] - traced[KEYS[0]][0]) <= ALPHA_TOLERANCE
    assert np.all(np.abs(np.asarray(raster[KEYS[1]]) - traced[KEYS[1]]) <= KD_TOLERANCE)


# Catches: outputs missing or inconsistent with each other (JSON vs XML vs the scene's values), the
# confirmation not rendering the fitted scene (its error would stay at the start's).
def test_command_writes_outputs_and_confirms_the_fit(files, tmp_path, capsys):
    scene, target = files
    out, record_path = tmp_path / "out", tmp_path / "fit.json"
    status = main(["fit-image", str(scene), str(target), "--params", ",".join(KEYS), "--iterations", "80",
                   "--lr", "0.06", "--confirm-spp", "16", "-o", str(out), "--json", str(record_path)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "iteration 80/80  loss" in printed and "confirmation:" in printed
    for name in ("convergence.png", "fitted.xml", "start.exr", "fit.exr", "confirm.exr"):
        assert (out / name).stat().st_size > 0
    record = json.loads(record_path.read_text())
    assert set(record["parameters"]) == set(KEYS) and len(record["losses"]) == 80
    assert record["start"][KEYS[0]] == pytest.approx([START_ALPHA])
    assert abs(record["parameters"][KEYS[0]][0] - TRUE_ALPHA) < 0.05
    # The path tracer's render of the fitted scene matches the target far better than the start did.
    assert record["confirm"]["relative_rmse"] < 0.25 * record["confirm"]["start_relative_rmse"]
    assert record["confirm"]["relative_rmse"] < 0.05
    xml = (out / "fitted.xml").read_text()
    assert f'<float name="alpha" value="{record["parameters"][KEYS[0]][0]:.6g}"/>' in xml
    assert '<rgb name="diffuse_reflectance" value="' in xml
    confirm = io.read_image(out / "confirm.exr")
    assert confirm.shape[:2] == (32, 32) and np.all(np.isfinite(confirm))


def run_error(args, capsys):
    status = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    return status, err[-1] if err else ""


# Catches: a typo failing deep inside Mitsuba, or without the names the user meant.
def test_unknown_key_names_the_nearest_keys(files, capsys):
    scene, target = files
    status, err = run_error(["fit-image", str(scene), str(target), "--params", "ball.bsdf.alpah.value"], capsys)
    assert status == 2
    assert err.startswith("mitsuba-shade: error: unknown parameter 'ball.bsdf.alpah.value'")
    assert "ball.bsdf.alpha.value" in err


# Catches: fitting integer data (faces) or parameters the rasterizer never reads (the camera), whose
# gradient would silently be zero.
@pytest.mark.parametrize("key, message", [("ball.faces", "is not differentiable"),
                                          ("ball.vertex_texcoords", "the rasterizer does not read parameter")])
def test_keys_that_cannot_be_fitted_are_refused(files, capsys, key, message):
    scene, target = files
    status, err = run_error(["fit-image", str(scene), str(target), "--params", key], capsys)
    assert status == 2 and message in err and key in err


# Catches: a target of another size broadcast or cropped, a NaN target giving a NaN fit.
def test_bad_targets_are_refused(files, tmp_path, capsys):
    scene, _ = files
    small = tmp_path / "small.exr"
    io.write_image(small, np.full((16, 24, 3), 0.2, np.float32))
    status, err = run_error(["fit-image", str(scene), str(small), "--params", KEYS[0]], capsys)
    assert status == 2 and "is 24x16 pixels but the scene's film is 32x32" in err
    nan_target = target_image().copy()
    nan_target[3, 4, 1] = np.nan
    bitmap = tmp_path / "nan.exr"
    mi.Bitmap(nan_target).write(str(bitmap))  # io.write_image refuses NaN: write it raw
    status, err = run_error(["fit-image", str(scene), str(bitmap), "--params", KEYS[0]], capsys)
    assert status == 2 and "NaN or Inf" in err


# Catches: overwriting an earlier fit's outputs without --force, and a learning rate of 0 or below.
def test_existing_outputs_and_bad_learning_rates_are_refused(files, tmp_path, capsys):
    scene, target = files
    out = tmp_path / "out"
    out.mkdir()
    (out / "fitted.xml").write_text("keep me")
    status, err = run_error(["fit-image", str(scene), str(target), "--params", KEYS[0], "-o", str(out)], capsys)
    assert status == 2 and "exists; pass --force" in err
    assert (out / "fitted.xml").read_text() == "keep me"
    status, err = run_error(["fit-image", str(scene), str(target), "--params", KEYS[0], "--lr", "0"], capsys)
    assert status == 2 and "--lr: must be in" in err


# Catches: a diverging optimisation writing NaN parameters (or crashing): a light so bright that
# the loss's gradient overflows float32 makes Adam's next values NaN; the fit must stop there and
# keep the last parameters whose loss was finite.
def test_diverging_fit_stops_and_keeps_the_last_good_parameters(files, tmp_path, capsys):
    scene, target = files
    record_path = tmp_path / "fit.json"
    status = main(["fit-image", str(scene), str(target), "--params", "light.intensity.value", "--lr", "1",
                   "--iterations", "5", "--confirm-spp", "2", "-D", "intensity=1e18", "-o", str(tmp_path / "out"),
                   "--json", str(record_path)])
    captured = capsys.readouterr()
    assert status == 1
    assert "the optimisation diverged" in captured.err and "kept the parameters of iteration" in captured.err
    record = json.loads(record_path.read_text())
    assert record["diverged_at_iteration"] is not None and record["diverged_at_iteration"] <= 5
    assert np.all(np.isfinite(record["parameters"]["light.intensity.value"]))
    assert len(record["losses"]) == record["diverged_at_iteration"] - 1
    assert "NaN" not in (tmp_path / "out" / "fitted.xml").read_text()


# Catches: a point light's position refused as "not differentiable" (Mitsuba flags it so for its own
# renderers) although the rasterizer reads and differentiates it; and prb accepting it, whose backward
# pass then fails with a traceback. Failed before the fix: check_keys refused it for both renderers.
def test_light_position_is_fitted_by_the_rasterizer_and_refused_for_prb(files, capsys):
    scene_path, target = files
    scene = mi.load_string(scene_text(TRUE_ALPHA, TRUE_KD))  # the target's material; only the light is off
    params = mi.traverse(scene)
    params["light.position"] = mi.Point3f(1.4, 2.5, 3.0)
    params.update()
    result = fit_image.fit(scene, target_image(), ["light.position"], 30, 0.05)
    assert result.diverged_at is None and result.losses[-1] < 0.5 * result.losses[0]
    truth = np.array([2.0, 2.0, 3.0])
    start_distance = np.linalg.norm(np.asarray(result.start["light.position"]) - truth)
    assert np.linalg.norm(np.asarray(result.values["light.position"]) - truth) < 0.6 * start_distance
    status, err = run_error(["fit-image", str(scene_path), str(target), "--params", "light.position",
                             "--renderer", "prb"], capsys)
    assert status == 2 and "'light.position' is not differentiable by Mitsuba's prb" in err


# Catches: a folder given as the target reported as missing, and a --json path that is a folder
# passing the checks and failing (with a traceback, after the whole fit) when written with --force.
# Failed before the fix: the target said "does not exist", the --json folder was accepted with --force.
def test_folders_where_files_go_are_refused(files, tmp_path, capsys):
    scene, target = files
    folder = tmp_path / "folder.exr"
    folder.mkdir()
    status, err = run_error(["fit-image", str(scene), str(folder), "--params", KEYS[0]], capsys)
    assert status == 2 and err == f"mitsuba-shade: error: target image '{folder}' is a folder; give an .exr or .png file"
    record = tmp_path / "fit.json"
    record.mkdir()
    status, err = run_error(["fit-image", str(scene), str(target), "--params", KEYS[0], "-o", str(tmp_path / "out"),
                             "--json", str(record), "--force"], capsys)
    assert status == 2 and f"output '{record}' is a directory" in err
    assert not (tmp_path / "out").exists()  # refused before any work


# Catches: a step whose overflowing gradient makes Adam's next BSDF value NaN, which our cooktorrance
# refuses in params.update() (the command then failed with exit 2 mid-fit, writing nothing); the fit
# must stop there and keep the last finite values. Failed before the fix (InputError from the plugin).
def test_nan_parameters_after_a_step_stop_the_fit():
    scene = mi.load_string(scene_text(), intensity="3e18")
    result = fit_image.fit(scene, target_image(), [KEYS[0]], 5, LR)
    assert result.diverged_at is not None and len(result.losses) == result.diverged_at
    assert result.values[KEYS[0]] == pytest.approx([START_ALPHA])  # the last values whose loss was finite
    assert np.isfinite(result.image).all()


# Catches: a start that cannot be compared with the target in float32 (its loss is already Inf)
# running the path traces and the fit anyway and then failing, or reporting a divergence to be cured
# with a smaller --lr; it is refused before the path traces, nothing written. Failed before the fix
# (here: the whole run, then "refusing to write '.../confirm.exr': 4 pixels are NaN or Inf").
def test_a_start_with_an_infinite_loss_is_refused(files, tmp_path, capsys):
    scene, target = files
    out = tmp_path / "out"
    status, err = run_error(["fit-image", str(scene), str(target), "--params", KEYS[0], "-D", "intensity=3e38",
                             "-o", str(out)], capsys)
    assert status == 2 and "the loss of the starting values is NaN or Inf" in err
    assert not out.exists()
    assert fit_image.image_loss(target_image(), target_image()) == 0.0  # the check itself is not always Inf


# Catches: a prb step of more samples than Dr.Jit's arrays hold (or memory allows) failing inside
# Mitsuba's custom AD operation ("unexpected RuntimeError", after the start's path trace); it is
# refused before any work. Failed before the fix (exit 1 with that message).
def test_prb_samples_per_step_beyond_the_limits_are_refused(files, tmp_path, capsys):
    scene, target = files
    status, err = run_error(["fit-image", str(scene), str(target), "--params", KEYS[0], "--renderer", "prb",
                             "--spp", "4294967295", "-o", str(tmp_path / "out")], capsys)
    assert status == 2 and err.startswith("mitsuba-shade: error: a 32x32 render (4294967295 spp per pass)")
    assert not (tmp_path / "out").exists()


# Catches: the library's fit() taking a learning rate of 0 (no step), a negative one (gradient
# ascent, away from the target), NaN, or no iterations at all, without a word. Failed before the fix
# (nothing was refused: lr=-0.05 ran and moved alpha away from the target).
@pytest.mark.parametrize("option", [{"lr": 0.0}, {"lr": -0.05}, {"lr": float("nan")}, {"lr": "0.1"},
                                    {"iterations": 0}, {"iterations": 2.5}, {"spp": 0}])
def test_fit_refuses_bad_options(option):
    scene = mi.load_string(scene_text())
    arguments = {"iterations": 3, "lr": LR, **option}
    with pytest.raises(io.InputError, match=f"{next(iter(option))} must be"):
        fit_image.fit(scene, target_image(), [KEYS[0]], **arguments)


# A phong ball for the fits of a scaled parameter (the exponent is optimised in units of its start).
PHONG_SCENE = SCENE.replace(
    '<bsdf type="cooktorrance"><float name="alpha" value="$alpha"/><string name="fresnel" value="dielectric"/>\n'
    '            <rgb name="diffuse_reflectance" value="$kd"/></bsdf>',
    '<bsdf type="phong"><float name="exponent" value="$exponent"/><rgb name="diffuse_reflectance" value="0.1"/>'
    '<rgb name="specular_reflectance" value="0.6"/></bsdf>')
#: The phong fit's start and truth: the truth lies far below the start, in units of the start (1000),
#: 0.002, below what a clamp in the wrong units allows (the range's low end 1e-2 read as 1e-2 x 1000 = 10).
START_EXPONENT, TRUE_EXPONENT = 1000.0, 2.0


def phong_scene(exponent):
    assert "phong" in PHONG_SCENE  # the replacement above found its text
    return mi.load_string(PHONG_SCENE.format(alpha=0, kd=0, mesh=MESH), exponent=str(exponent))


def raster_image(scene):
    from mitsuba_shade.raster import Renderer, from_mitsuba

    return Renderer(from_mitsuba(scene)).render_tensor(shading="phong", params=mi.traverse(scene)).numpy()


# Catches: the range clamp applied to the optimiser's value, which is in units of the parameter's scale,
# instead of to the parameter (dr.clip(x, low, high) for dr.clip(x, low / scale, high / scale)): the
# exponent, started at 1000, could then not go below 1e-2 x 1000 = 10, and the fit would stall there,
# far from the target's 2. Killed by that mutation (checked: the kept exponent was 10.0).
def test_range_clamp_is_in_the_parameters_own_units():
    target = raster_image(phong_scene(TRUE_EXPONENT))
    result = fit_image.fit(phong_scene(START_EXPONENT), target, ["ball.bsdf.exponent.value"], 40, LR)
    (exponent,) = result.values["ball.bsdf.exponent.value"]
    assert fit_image.value_range("ball.bsdf.exponent.value", "phong")[0] <= exponent < 5.0, exponent
    assert result.best_loss < 0.01 * result.losses[0]


# Catches: the scene given the values after the last step although the loss rose at the end (Adam is not
# monotone; a large learning rate makes it oscillate): the kept values must be those of the lowest loss
# evaluated, and the image of the kept scene must have that loss. Failed before the fix (the last values
# were kept: the final image's loss was above the minimum of the losses).
def test_the_best_iterate_is_kept_when_the_loss_rose():
    scene = mi.load_string(scene_text())
    result = fit_image.fit(scene, target_image(), [KEYS[0]], 12, 0.5)
    evaluated = result.losses + [result.final_loss]
    assert evaluated[-1] > min(evaluated)  # the loss did rise at the end (else keeping the last would be right)
    assert result.best_loss == min(evaluated) == evaluated[result.best_iteration - 1]
    assert fit_image.image_loss(result.image, target_image()) == pytest.approx(result.best_loss, rel=1e-4)
    assert mi.traverse(scene)[KEYS[0]][0] == pytest.approx(result.values[KEYS[0]][0])


# Catches: Ctrl-C in a long fit throwing the whole fit away (no output folder, no JSON; the interrupt
# went straight up to main), the files of an interrupted fit disagreeing with each other, and the kept
# values not being the best so far. The command runs in its own process and gets a real SIGINT after
# some iterations. Failed before the fix (exit 130, and neither the folder nor the JSON existed).
def test_ctrl_c_during_the_fit_writes_the_best_values_so_far_and_exits_130(files, tmp_path):
    scene, target = files
    out, record_path = tmp_path / "out", tmp_path / "fit.json"
    status, printed, err = interrupting.interrupt_when(
        ["fit-image", scene, target, "--params", ",".join(KEYS), "--iterations", "1000000", "--confirm-spp", "2",
         "-o", out, "--json", record_path], r"^iteration 8/", cwd=tmp_path)
    assert status == 130, err
    assert "interrupted" in err.splitlines()[-1] and "Traceback" not in err
    record = json.loads(record_path.read_text())
    assert record == json.loads((out / "fitted.json").read_text())
    assert record["interrupted"] is True and record["confirm"] is None
    assert 8 <= record["iterations"] == len(record["losses"]) < 1000000
    best = int(np.argmin(record["losses"]))
    assert record["best_iteration"] == best + 1 and record["best_loss"] == record["losses"][best]
    assert record["parameters"][KEYS[0]] != pytest.approx(record["start"][KEYS[0]])  # the fit had moved
    xml = (out / "fitted.xml").read_text()
    assert f'<float name="alpha" value="{record["parameters"][KEYS[0]][0]:.6g}"/>' in xml
    for name in ("convergence.png", "start.exr", "fit.exr"):
        assert (out / name).stat().st_size > 0
    assert not (out / "confirm.exr").exists()  # the confirmation never ran: no image claims it did
    # fit.exr is the rasterizer's image of the kept values: its loss is the best loss recorded.
    assert fit_image.image_loss(io.read_image(out / "fit.exr"), target_image()) == pytest.approx(
        record["best_loss"], rel=1e-3)


# Catches: the confirmation path trace rendered with the same random seed as the target's own render (seed 0, as
# `mitsuba-shade render` uses): both would share their noise, and a fit at the true values would
# look perfect (the documented trap that made fits look 5x better). Here the scene starts at the true
# values and the fit barely moves (lr 1e-4), so the confirmation's error must be the noise of two
# independent renders. Killed by that mutation (checked: seed=0 in the confirm render gave an error
# about 1e-4).
def test_the_confirmation_does_not_share_the_targets_noise(tmp_path, capsys):
    scene = tmp_path / "scene.xml"
    scene.write_text(scene_text(TRUE_ALPHA, TRUE_KD))
    target = tmp_path / "target.exr"
    assert main(["render", str(scene), "-o", str(target), "--spp", str(NOISY_SPP)]) == 0
    record_path = tmp_path / "fit.json"
    assert main(["fit-image", str(scene), str(target), "--params", "light.intensity.value", "--iterations", "1",
                 "--lr", "1e-4", "--confirm-spp", str(NOISY_SPP), "-o", str(tmp_path / "out"),
                 "--json", str(record_path)]) == 0
    confirm = json.loads(record_path.read_text())["confirm"]
    independent = fit_image.relative_rmse(io.render(mi.load_file(str(scene)), spp=NOISY_SPP, seed=NOISE_SEED),
                                          io.read_image(target))
    assert independent > 0.02  # the noise is large enough to tell shared from independent noise
    assert confirm["relative_rmse"] > 0.5 * independent
    assert confirm["start_relative_rmse"] > 0.5 * independent


#: Samples per pixel of the target and the confirmation in the shared-noise test: few, so the noise is large.
NOISY_SPP = 4
#: A seed of neither the target nor the confirmation: the reference for the noise of independent renders.
NOISE_SEED = 31337


# Catches: the default OUTDIR written beside the scene (SCENE.fit in the scene's folder, so the
# README's example left files in docs/), and --help saying something else. Failed before the fix
# (the outputs went into inputs/scene.fit).
def test_default_outputs_go_into_the_working_folder(files, tmp_path, monkeypatch, capsys):
    scene, target = files
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    scene, target = scene.rename(inputs / scene.name), target.rename(inputs / target.name)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["fit-image", str(scene), str(target), "--params", KEYS[0], "--iterations", "2",
                 "--confirm-spp", "1"]) == 0
    assert sorted(p.name for p in inputs.iterdir()) == ["scene.xml", "target.exr"]
    assert (work / "out" / "scene.fit" / "fitted.json").is_file()
    assert main(["fit-image", "--help"]) == 0
    assert "out/SCENE.fit in the working folder" in " ".join(capsys.readouterr().out.split())


# Catches: vertex data fitted without --json existing nowhere (fitted.xml only says where to look):
# OUTDIR/fitted.json holds every value. Failed before the fix (fitted.xml said "see the --json
# output", and no file held the positions).
def test_vertex_values_are_written_without_json(files, tmp_path, capsys):
    scene, target = files
    out = tmp_path / "out"
    assert main(["fit-image", str(scene), str(target), "--params", "ball.vertex_positions", "--iterations", "2",
                 "--lr", "0.001", "--confirm-spp", "1", "-o", str(out)]) == 0
    positions = json.loads((out / "fitted.json").read_text())["parameters"]["ball.vertex_positions"]
    vertices = mi.traverse(mi.load_string(scene_text()))["ball.vertex_positions"]
    assert len(positions) == np.asarray(vertices).size and np.all(np.isfinite(positions))
    assert 'see "parameters" in fitted.json' in (out / "fitted.xml").read_text()



# Catches: fit-image keeping a range table of its own beside the plugins' declarations (alpha was kept in
# [1e-3, 1] while the declaration fits [1e-3, 10]; ward's alpha is declared within (0, 1]); and a built-in's
# parameter left unbounded because its class name was not matched to its declaration.
def test_ranges_are_the_declared_fit_bounds():
    from mitsuba_shade import _registry

    for plugin, name in (("cooktorrance", "alpha"), ("ward", "alpha"), ("phong", "exponent")):
        declared = _registry.declaration(plugin).parameter(name).fit
        assert fit_image.value_range(f"ball.bsdf.{name}.value", plugin) == (declared.low, declared.high)
    assert fit_image.value_range("ball.bsdf.alpha.value", "ward")[1] == 1.0
    assert fit_image.value_range("light.intensity.value") == (0.0, math.inf)
    assert fit_image.value_range("ball.bsdf.alpha.value") == (-math.inf, math.inf)  # control: no owner known
    for spec, plugin in (({"type": "roughconductor"}, "roughconductor"), ({"type": "diffuse"}, "diffuse"),
                         ({"type": "plastic"}, "plastic"), ({"type": "cooktorrance"}, "cooktorrance")):
        assert fit_image.plugin_of(mi.load_dict(spec)) == plugin
