"""The `mitsuba-shade render` and `demo` commands: outputs, policy, errors."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main

ROOT = Path(__file__).resolve().parents[1]

@pytest.fixture
def scene_file(tiny_scene):
    return tiny_scene(spp=4, res_x=24)


def test_render_writes_png_and_exr(scene_file, tmp_path, capsys):
    png, exr = tmp_path / "out.png", tmp_path / "out.exr"
    assert main(["render", str(scene_file), "-o", str(png), "--spp", "2"]) == 0
    assert main(["render", str(scene_file), "-o", str(exr), "--seed", "3"]) == 0
    assert f"wrote {png}" in capsys.readouterr().out
    image = io.read_image(exr)
    assert image.shape == (16, 24, 3)
    assert np.isfinite(image).all() and image.max() > 0.1
    assert io.read_image(png).shape[:2] == (16, 24)


def test_resolution_and_defines_are_applied(scene_file, tmp_path):
    out_a, out_b = tmp_path / "a.exr", tmp_path / "b.exr"
    assert main(["render", str(scene_file), "-o", str(out_a), "--resolution", "20x10", "-D", "exponent=5"]) == 0
    assert main(["render", str(scene_file), "-o", str(out_b), "--resolution", "20x10", "-D", "exponent=500"]) == 0
    a, b = io.read_image(out_a), io.read_image(out_b)
    assert a.shape == (10, 20, 3)
    # A sharper lobe concentrates the highlight: the brightest pixel grows.
    assert b.max() > a.max()


def test_existing_output_is_kept_without_force(scene_file, tmp_path, capsys):
    out = tmp_path / "keep.exr"
    out.write_bytes(b"precious")
    assert main(["render", str(scene_file), "-o", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert out.read_bytes() == b"precious"
    assert main(["render", str(scene_file), "-o", str(out), "--force"]) == 0
    assert io.read_image(out).shape == (16, 24, 3)


@pytest.mark.parametrize("args, message", [
    (["render", "missing.xml"], "does not exist"),
    (["render", "{scene}", "-o", "{tmp}/x.jpg"], "must end in one of"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "big"], "expects WxH"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "0x10"], "between 1x1"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "novalue"], "name=value"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--spp", "0"], "--spp: must be from 1 to"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "exponent=-1"], "phong: parameter 'exponent' is -1;"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "exponent=abc"], "could not load scene"),
    (["render", "{malformed}", "-o", "{tmp}/x.exr"], "could not load scene"),
])
def test_bad_input_is_one_clear_message(args, message, scene_file, tmp_path, capsys):
    malformed = tmp_path / "bad.xml"
    malformed.write_text("<scene version='3.0.0'><shape type='sphere'>")
    args = [a.format(scene=scene_file, tmp=tmp_path, malformed=malformed) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error:") and message in err
    assert err.count("\n") == 1, err  # one line, no traceback
    assert not (tmp_path / "x.exr").exists()


def test_console_script_is_installed():
    exe = shutil.which("mitsuba-shade") or str(Path(sys.executable).parent / "mitsuba-shade")
    result = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for command in ("render", "demo"):
        assert command in result.stdout


def test_demo_renders_every_scene(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--scenes", str(ROOT / "scenes"), "-o", str(out), "--spp", "1"]) == 0
    for scene in (ROOT / "scenes").glob("*.xml"):
        image = io.read_image(out / f"{scene.stem}.exr")
        assert np.isfinite(image).all() and image.mean() > 0.005, scene.name
        assert (out / f"{scene.stem}.png").is_file()
        row = io.read_image(out / f"{scene.stem}.raster.png")
        # five labelled panels in a grid no wider than the strip's limit (a band of text above each row)
        from mitsuba_shade.raster.strip import MAX_STRIP_WIDTH

        columns = min(5, max(1, MAX_STRIP_WIDTH // image.shape[1]))
        rows = -(-5 // columns)
        assert row.shape[1] == columns * image.shape[1] and rows * image.shape[0] < row.shape[0]
        assert row.shape[0] < rows * image.shape[0] * 1.5 and row.mean() > 0.005
    assert (out / "lobes_phong_vs_roughplastic.png").stat().st_size > 10_000
    # Each time-varying scene is also animated: a GIF of DEMO_ANIMATION_FRAMES frames that change over time
    # (catches a frame time that never reaches the scene, which would give identical frames), and only those.
    import imageio.v3 as iio

    from mitsuba_shade.commands import demo

    animated = {p.stem for p in demo._animated_scenes(sorted((ROOT / "scenes").glob("*.xml")))}
    assert animated >= {"copper_weathering", "paint_drying", "fruit_ripening"}
    assert {p.stem for p in out.glob("*.gif")} == animated
    for name in animated:
        frames = iio.imread(out / f"{name}.gif", index=None)
        assert frames.shape[0] == demo.DEMO_ANIMATION_FRAMES, name
        assert frames.shape[1:3] == demo.DEMO_ANIMATION_RESOLUTION[::-1], name
        first, last = frames[0].astype(float), frames[-1].astype(float)
        assert np.abs(first - last).mean() > 2.0, name  # of 255: the appearance changed from t = 0 to t = 1
    # A second run refuses before rendering anything.
    assert main(["demo", "--scenes", str(ROOT / "scenes"), "-o", str(out), "--spp", "1"]) == 2


def test_write_image_refuses_nan(tmp_path):
    image = np.ones((4, 4, 3), np.float32)
    image[1, 2, 0] = np.nan
    with pytest.raises(io.InputError, match="NaN"):
        io.write_image(tmp_path / "nan.exr", image)
    assert not any(tmp_path.iterdir())


def test_demo_finds_time_varying_scenes_by_their_xml_not_their_spelling(tmp_path):
    """A ``timevarying`` texture written with single quotes or nested in a BSDF still makes a scene
    animated; a scene without one, or a malformed file, does not (catches a text search for one
    spelling of the attribute, which missed the first)."""
    from mitsuba_shade.commands import demo

    quoted = tmp_path / "quoted.xml"
    quoted.write_text("<scene version='3.0.0'><bsdf type='diffuse'><texture type='timevarying' name='reflectance'/>"
                      "</bsdf></scene>")
    still = tmp_path / "still.xml"
    still.write_text('<scene version="3.0.0"><bsdf type="diffuse"/></scene>')
    broken = tmp_path / "broken.xml"
    broken.write_text('<scene version="3.0.0"><texture type="timevarying">')
    assert demo._animated_scenes([quoted, still, broken]) == [quoted]


def test_default_outputs_go_to_out_in_the_working_folder_never_beside_the_scene(scene_file, tmp_path,
                                                                                 monkeypatch, capsys):
    """``render`` and ``raster`` without -o write out/SCENE.exr and out/SCENE.raster.exr in the working folder;
    the scene's folder gains nothing; --help names exactly those paths.
    Catches: defaults derived from the scene path (files left in a repository's docs/), and a --help that
    promises SCENE.exr while raster writes SCENE.raster.exr."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    scene_folder = sorted(p.name for p in scene_file.parent.iterdir())
    stem = scene_file.stem
    assert main(["render", str(scene_file), "--spp", "2"]) == 0
    assert main(["raster", str(scene_file)]) == 0
    assert f"wrote out/{stem}.raster.exr" in capsys.readouterr().out
    assert sorted(p.name for p in (work / "out").iterdir()) == [f"{stem}.exr", f"{stem}.raster.exr"]
    assert sorted(p.name for p in scene_file.parent.iterdir()) == scene_folder
    for command, default in (("render", "out/SCENE.exr"), ("raster", "out/SCENE.raster.exr")):
        assert main([command, "--help"]) == 0
        assert default in " ".join(capsys.readouterr().out.split())
