"""``mitsuba-shade animate`` and :mod:`mitsuba_shade.animate`: frame times, the open shutter (statistically
the mean of stills), frames as EXR + PNG, GIF and MP4, resume after an interruption, --force, --raster, and
the refusals before any work.
"""

import json
import os
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import animate, io
from mitsuba_shade.cli import main

#: A sphere whose diffuse reflectance grows 0.05 -> 0.95 along a smoothstep over t in [0, 1], lit by a point
#: light, direct lighting only: every pixel is linear in the reflectance.
SCENE = """<scene version="3.0.0">
    <default name="spp" value="4"/>
    <integrator type="path"><integer name="max_depth" value="2"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
            <rfilter type="box"/></film>
    </sensor>
    <emitter type="point"><point name="position" x="1" y="1" z="4"/><rgb name="intensity" value="16"/></emitter>
    <shape type="sphere">
        <bsdf type="diffuse">
            <texture type="timevarying" name="reflectance">
                <float name="start" value="0.05"/><float name="end" value="0.95"/>
                <string name="curve" value="smoothstep"/>
            </texture>
        </bsdf>
    </shape>
</scene>
"""


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "growing.xml"
    path.write_text(SCENE)
    return path


def cli(*args) -> int:
    return main(["animate", *map(str, args)])


def mtimes(folder: Path) -> dict:
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.iterdir())}


# --- frame times and the shutter -------------------------------------------------------

def test_frame_times_run_from_t0_to_t1_inclusive():
    """t_k = t0 + k (t1 - t0) / (N - 1); one frame is at t0.
    Catches: an off-by-one (k / N: the last frame short of t1), a division by zero for one frame."""
    assert animate.frame_times(5, 0.0, 1.0) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert animate.frame_times(3, -1.0, 2.0) == [-1.0, 0.5, 2.0]
    assert animate.frame_times(1, 0.3, 0.9) == [0.3]


def _image_means(images, mask):
    return np.array([img[mask].mean() for img in images])


def test_an_open_shutter_frame_is_the_mean_of_the_stills_over_its_interval(scene_file):
    """A frame whose shutter is open over [0, 0.5] equals, statistically, the mean of 16 stills at the
    midpoints of equal sub-intervals: |z| < 4 for the difference of the image means (noise estimated from 8
    independently seeded batches of the open-shutter frame). The appearance at the interval's middle
    (t = 0.25; smoothstep: phi 0.156 against the mean 0.1875) is rejected by the same test (|z| > 10).
    Catches: a shutter that does not open (every ray at t0), time drawn over the wrong interval, the frame
    rendered at its mid time."""
    scene = io.load_scene(scene_file)
    spp, shutter = 16, 0.5
    batches = [animate.render_frame(scene, 0.0, shutter, spp=spp, seed=101 + b) for b in range(8)]
    stills = [animate.render_frame(scene, (j + 0.5) * shutter / 16, 0.0, spp=spp, seed=7 + j) for j in range(16)]
    middle = [animate.render_frame(scene, shutter / 2, 0.0, spp=spp, seed=300 + j) for j in range(4)]
    mask = np.mean(stills, axis=0).sum(axis=-1) > 0.01  # the sphere
    a, s, m = _image_means(batches, mask), _image_means(stills, mask), _image_means(middle, mask)
    sigma = a.std(ddof=1)  # one spp-16 render's image-mean noise; the stills have the same spp
    z_mean = (a.mean() - s.mean()) / (sigma * np.sqrt(1 / len(a) + 1 / len(s)))
    z_middle = (a.mean() - m.mean()) / (sigma * np.sqrt(1 / len(a) + 1 / len(m)))
    print(f"open shutter {a.mean():.5f} +- {sigma / np.sqrt(len(a)):.5f}, mean of stills {s.mean():.5f}, "
          f"still at the middle {m.mean():.5f}; z {z_mean:.2f} / {z_middle:.2f}")
    assert abs(z_mean) < 4
    assert abs(z_middle) > 10
    assert mi.traverse(scene.sensors()[0])["shutter_open_time"] == 0.0  # the last still closed it again


# --- the command -----------------------------------------------------------------

def test_frames_are_exr_and_png_at_their_times_and_the_gif_holds_them(scene_file, tmp_path, capsys):
    """3 frames over [0, 1]: frame_000K.exr/.png, a manifest, and a GIF of 3 frames; frame k is the library's
    still at t_k (the same seed), and the appearance grows from frame to frame.
    Catches: frames all rendered at t0, frames misnumbered, a GIF with the wrong frame count or order."""
    import imageio.v3 as iio

    out = tmp_path / "frames"
    assert cli(scene_file, "--frames", 3, "-o", out, "--gif", tmp_path / "a.gif", "--spp", 8) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["animation.json"] + [f"frame_000{k}.{e}" for k in range(3) for e in ("exr", "png")]
    frames = [io.read_image(out / f"frame_000{k}.exr")[..., :3] for k in range(3)]
    scene = io.load_scene(scene_file)
    for k, t in enumerate((0.0, 0.5, 1.0)):
        np.testing.assert_array_equal(frames[k], animate.render_frame(scene, t, spp=8, seed=0))
    assert frames[0].mean() < frames[1].mean() < frames[2].mean()
    gif = iio.imread(tmp_path / "a.gif", index=None)
    # Strictly increasing: a GIF that repeats one frame three times has "sorted" means too.
    assert gif.shape[0] == 3 and np.all(np.diff(gif[..., :3].reshape(3, -1).mean(axis=1)) > 0)
    assert "wrote 3 frame(s)" in capsys.readouterr().out


def test_the_strip_shows_evenly_spaced_frames_side_by_side(scene_file, tmp_path):
    """--strip with 3 of 5 frames: frames 0, 2, 4 side by side with 2-pixel gaps, each equal to its EXR, under
    a band with its time. Catches: the wrong frames picked (not the first and last), a strip of the wrong
    width, the t labels missing or all alike (the band would be the same over every frame)."""
    from mitsuba_shade.raster import strip as strips

    out = tmp_path / "f"
    assert cli(scene_file, "--frames", 5, "-o", out, "--strip", tmp_path / "s.exr", "--strip-frames", 3) == 0
    strip = io.read_image(tmp_path / "s.exr")[..., :3]
    band = strip.shape[0] - 24
    assert band > 0 and strip.shape[1] == 3 * 24 + 2 * 2
    bands = []
    for slot, k in enumerate((0, 2, 4)):
        frame = io.read_image(out / f"frame_000{k}.exr")[..., :3]
        np.testing.assert_array_equal(strip[band:, slot * 26:slot * 26 + 24], frame)
        bands.append(strip[:band, slot * 26:slot * 26 + 24, 0])
        assert (bands[-1] == strips.TEXT_VALUE).sum() > 5
    assert not np.array_equal(bands[0], bands[1]) and not np.array_equal(bands[1], bands[2])
    assert animate.strip_indices(12, 5) == [0, 3, 6, 8, 11] and animate.strip_indices(2, 5) == [0, 1]


def test_mp4_has_every_frame(scene_file, tmp_path):
    """An MP4 through imageio-ffmpeg with N frames (odd film sizes padded to even).
    Catches: ffmpeg refusing odd sizes, frames dropped."""
    import imageio.v3 as iio

    video = tmp_path / "a.mp4"
    assert cli(scene_file, "--frames", 4, "-o", tmp_path / "f", "--mp4", video, "--resolution", "23x17") == 0
    frames = iio.imread(video, index=None, plugin="FFMPEG")
    assert frames.shape[:3] == (4, 18, 24)


def test_an_interrupted_run_keeps_its_frames_and_resume_renders_only_the_rest(scene_file, tmp_path, capsys):
    """Interrupted after 2 of 4 frames: those 2 stay; --resume renders frames 2 and 3 only (the kept files
    untouched) and the result equals an uninterrupted run's frames bit for bit.
    Catches: frames written only at the end (all lost), --resume re-rendering everything, a resumed frame at
    the wrong time."""
    out = tmp_path / "frames"
    settings = animate.Settings(scene=str(scene_file.resolve()), frames=4, spp=4)
    scene = io.load_scene(scene_file)

    def stop_after_two(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        animate.render_animation(scene, out, settings, animate.plan(out, settings), progress=stop_after_two)
    kept = mtimes(out)
    assert sorted(kept) == ["animation.json", "frame_0000.exr", "frame_0000.png", "frame_0001.exr",
                            "frame_0001.png"]
    assert cli(scene_file, "--frames", 4, "-o", out, "--spp", 4, "--resume") == 0
    assert "wrote 2 frame(s)" in capsys.readouterr().out
    after = mtimes(out)
    assert all(after[name] == kept[name] for name in kept if name.startswith("frame"))
    whole = tmp_path / "whole"
    assert cli(scene_file, "--frames", 4, "-o", whole, "--spp", 4) == 0
    for k in range(4):
        np.testing.assert_array_equal(io.read_image(out / f"frame_000{k}.exr"),
                                      io.read_image(whole / f"frame_000{k}.exr"))


def test_existing_frames_need_force_or_resume_and_force_renders_anew(scene_file, tmp_path, capsys):
    """A second run into the same folder is refused (one line, exit 2, nothing touched); --force renders every
    frame again; --resume with other settings is refused; --force with --resume is refused.
    Catches: frames silently overwritten, a resume that mixes frames of two different settings."""
    out = tmp_path / "frames"
    assert cli(scene_file, "--frames", 2, "-o", out) == 0
    before = mtimes(out)
    capsys.readouterr()
    assert cli(scene_file, "--frames", 2, "-o", out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds 4 frame file(s); pass --resume" in err
    assert cli(scene_file, "--frames", 2, "-o", out, "--spp", 2, "--resume") == 2
    assert "were made with other settings (spp differ)" in capsys.readouterr().err
    assert cli(scene_file, "--frames", 2, "-o", out, "--force", "--resume") == 2
    assert "exclude each other" in capsys.readouterr().err
    assert mtimes(out) == before
    assert cli(scene_file, "--frames", 2, "-o", out, "--force") == 0
    assert all(mtimes(out)[n] > before[n] for n in before if n.startswith("frame"))


def test_raster_frames_are_the_rasterizer_at_each_frame_time(scene_file, tmp_path):
    """--raster phong writes the rasterizer's image (model bsdf) at each t_k, which changes with t.
    Catches: the rasterizer called without the frame's time (every frame at t = 0)."""
    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    out = tmp_path / "r"
    assert cli(scene_file, "--frames", 3, "-o", out, "--raster", "phong") == 0
    renderer = raster.Renderer(from_mitsuba(io.load_scene(scene_file)))
    frames = [io.read_image(out / f"frame_000{k}.exr")[..., :3] for k in range(3)]
    for frame, t in zip(frames, (0.0, 0.5, 1.0)):
        np.testing.assert_array_equal(frame, renderer.render("phong", "bsdf", time=t))
    assert frames[0].mean() < frames[1].mean() < frames[2].mean()


# --- refusals before any work ---------------------------------------------------------

BAD = [
    (["--frames", "0"], "argument --frames: must be from 1 to 100000, got 0"),
    (["--frames", "3", "--t0", "2", "--t1", "1"], "--t0 (2) is after --t1 (1); allowed: t0 <= t1"),
    (["--frames", "3", "--t0", "nan"], "argument --t0: must be a finite number"),
    (["--frames", "3", "--shutter", "-0.5"], "--shutter is -0.5; allowed: a duration >= 0"),
    (["--frames", "3", "--gif", "{tmp}/a.png"], "must end in one of .gif, .mp4"),
    (["--frames", "3", "--fps", "0"], "--fps is 0; allowed"),
    (["--frames", "3", "--gif", "{tmp}/a.gif", "--mp4", "{tmp}/a.mp4"], "not allowed with argument"),
    # Failed before the bound: t1 - t0 overflowed to inf, every frame time was NaN, and the first frame was
    # rendered before its NaN pixels were refused; 1e300 alone is inf as a float32 ray time.
    (["--frames", "3", "--t0=-1e308", "--t1=1e308"], "--t0 is -1e+308; allowed: a number from -1e+12 to 1e+12"),
    (["--frames", "3", "--t0", "1e300", "--t1", "1e300"], "--t0 is 1e+300; allowed: a number from"),
    (["--frames", "3", "--shutter", "1e300"], "--shutter is 1e+300; allowed: a number from"),
    # Failed before: an empty -o was Path(""), the working folder, and the frames went there.
    (["--frames", "3", "-o", ""], "-o/--output is empty"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[b[1].split(" ")[0] + str(i) for i, b in enumerate(BAD)])
def test_bad_options_are_one_line_exit_2_before_any_work(args, message, scene_file, tmp_path, capsys, monkeypatch):
    """Catches: zero frames (a division by zero), t0 > t1 (a sequence that runs backwards unasked), a NaN time,
    a negative shutter, a video of unknown format, reaching the render first."""
    monkeypatch.chdir(tmp_path)  # an empty -o, were it accepted, writes into the working folder
    out = tmp_path / "frames"
    assert cli(scene_file, "-o", out, *[a.replace("{tmp}", str(tmp_path)) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists() and not list(tmp_path.glob("frame_*")), sorted(tmp_path.iterdir())


def test_an_unwritable_output_folder_and_an_existing_video_are_refused_before_any_work(scene_file, tmp_path,
                                                                                       capsys):
    """-o under a regular file, and an existing GIF without --force: refused, nothing rendered.
    Catches: frames rendered, then a crash when writing them; a video overwritten silently."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli(scene_file, "--frames", 2, "-o", blocker / "frames") == 2
    assert "is not a folder (it is a file)" in capsys.readouterr().err
    assert cli(scene_file, "--frames", 2, "-o", blocker) == 2
    assert "is a file" in capsys.readouterr().err
    gif = tmp_path / "a.gif"
    gif.write_bytes(b"GIF89a")
    assert cli(scene_file, "--frames", 2, "-o", tmp_path / "f", "--gif", gif) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert not (tmp_path / "f").exists() and gif.read_bytes() == b"GIF89a"


def test_resume_replaces_the_video_and_strip_of_its_own_sequence(scene_file, tmp_path, capsys):
    """--resume finishes a sequence whose GIF and strip exist: it renders the missing frame and rewrites both.
    Failed before the fix: the check let the existing video through for --resume but the write did not, so
    the run ended, after rendering, with 'created by another process ... pass --force'."""
    out, gif, strip = tmp_path / "frames", tmp_path / "a.gif", tmp_path / "strip.png"
    assert cli(scene_file, "--frames", 2, "-o", out, "--gif", gif, "--strip", strip) == 0
    (out / "frame_0001.png").unlink()
    before = gif.stat().st_mtime_ns, strip.stat().st_mtime_ns
    capsys.readouterr()
    assert cli(scene_file, "--frames", 2, "-o", out, "--gif", gif, "--strip", strip, "--resume") == 0, \
        capsys.readouterr().err
    assert "wrote 1 frame(s)" in capsys.readouterr().out
    assert gif.stat().st_mtime_ns > before[0] and strip.stat().st_mtime_ns > before[1]
    assert (out / "frame_0001.png").is_file()


def test_resume_renders_a_damaged_frame_again(scene_file, tmp_path, capsys):
    """A truncated kept PNG (or EXR) counts as missing for --resume: that frame is rendered again, the GIF and
    strip are made, exit 0; the intact frame is not touched.
    Failed before the fix: the damaged frame was kept (it exists) and the GIF/strip step then died with
    'unexpected RuntimeError: read 5 out of 8 bytes', exit 1."""
    out, gif, strip = tmp_path / "frames", tmp_path / "a.gif", tmp_path / "s.png"
    assert cli(scene_file, "--frames", 2, "-o", out, "--spp", 2) == 0
    kept = mtimes(out)
    (out / "frame_0001.png").write_bytes(b"junk\n")
    capsys.readouterr()
    assert cli(scene_file, "--frames", 2, "-o", out, "--spp", 2, "--resume", "--gif", gif, "--strip", strip) == 0
    assert "wrote 1 frame(s)" in capsys.readouterr().out
    assert io.read_image(out / "frame_0001.png").shape == (24, 24, 3) and gif.is_file() and strip.is_file()
    assert mtimes(out)["frame_0000.exr"] == kept["frame_0000.exr"]


@pytest.mark.parametrize("name", ["frame_0000.exr", "animation.json"])
def test_a_folder_where_a_frame_or_the_manifest_goes_is_refused_before_any_work(name, scene_file, tmp_path,
                                                                                capsys):
    """Even with --force, a folder named like a frame or the manifest: one line, exit 2, nothing written.
    Failed before the fix: 'Is a directory: .../.frame_0000.XXXX.tmp.exr' after rendering the frame."""
    out = tmp_path / "frames"
    (out / name).mkdir(parents=True)
    assert cli(scene_file, "--frames", 2, "-o", out, "--force") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"'{out / name}' is a folder where a frame or the manifest goes" in err, err
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_a_second_run_started_on_the_same_folder_stops_at_the_manifest(scene_file, tmp_path):
    """Two first runs planned on one empty folder at once: the one that writes animation.json second stops there,
    before rendering, and leaves the other's manifest as it was; --force/--resume runs (replace) still may
    replace it. Failed before the fix: the manifest and frames were always written with force, so the
    second run silently replaced the first one's manifest and mixed its frames in."""
    out = tmp_path / "frames"
    first = animate.Settings(scene=str(scene_file.resolve()), frames=2, spp=2)
    second = animate.Settings(scene=str(scene_file.resolve()), frames=2, spp=4)
    todo = animate.plan(out, second)  # planned while the folder was still empty
    animate.write_manifest(out, first, force=False)  # the other run got there first
    scene = io.load_scene(scene_file)
    with pytest.raises(io.InputError, match="created by another process"):
        animate.render_animation(scene, out, second, todo, replace=False)
    assert sorted(p.name for p in out.iterdir()) == ["animation.json"]
    assert json.loads((out / "animation.json").read_text()) == first.as_json()
    animate.render_animation(scene, out, second, todo, replace=True)
    assert json.loads((out / "animation.json").read_text()) == second.as_json()


def test_missing_imageio_is_named_before_any_work(scene_file, tmp_path, monkeypatch, capsys):
    """Without imageio a --gif run stops before rendering, naming the extra to install.
    Catches: frames rendered for an hour, then an ImportError traceback."""
    import builtins

    real_import = builtins.__import__

    def no_imageio(name, *args, **kwargs):
        if name.startswith("imageio"):
            raise ImportError(f"No module named '{name}'", name=name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_imageio)
    assert cli(scene_file, "--frames", 2, "-o", tmp_path / "f", "--gif", tmp_path / "a.gif") == 2
    assert "pip install 'mitsuba-shade[anim]'" in capsys.readouterr().err
    assert not (tmp_path / "f").exists()


def test_repo_scenes_render_a_still_at_a_chosen_time_and_change_over_time():
    """Each process scene: a still at -D time=0 and at time=1 differ clearly (the process happens), and the
    rasterizer's frames at those times differ too.
    Catches: a scene whose timevarying parameters do not reach the renderers (a fixed time left in, the shutter
    not set from $time)."""
    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    scenes = Path(__file__).resolve().parents[1] / "scenes"
    for name in ("copper_weathering", "paint_drying", "fruit_ripening"):
        tiny = {"spp": "4", "res_x": "32", "res_y": "18"}
        early = io.render(io.load_scene(scenes / f"{name}.xml", {**tiny, "time": "0"}), spp=4)[..., :3]
        late = io.render(io.load_scene(scenes / f"{name}.xml", {**tiny, "time": "1"}), spp=4)[..., :3]
        assert np.abs(early - late).mean() > 0.1 * early.mean(), name
        renderer = raster.Renderer(from_mitsuba(io.load_scene(scenes / f"{name}.xml", tiny)))
        a, b = renderer.render("phong", "bsdf", time=0.0), renderer.render("phong", "bsdf", time=1.0)
        assert np.abs(a - b).mean() > 0.05 * a.mean(), name


def test_outputs_are_not_left_half_written(scene_file, tmp_path):
    """No temporary files remain after a run (frames and manifest written atomically).
    Catches: '.tmp' leftovers that a later --resume would mistake for frames."""
    out = tmp_path / "frames"
    assert cli(scene_file, "--frames", 2, "-o", out, "--gif", tmp_path / "a.gif") == 0
    assert not [p for p in os.listdir(out) if ".tmp" in p] and not [p for p in os.listdir(tmp_path) if ".tmp" in p]


def test_the_shutter_option_reaches_every_frame_and_progress_counts_frames(scene_file, tmp_path):
    """Through the command, --shutter 0.5 makes frame k the library's open-shutter frame at t_k (same seed),
    which differs from the still; the progress callback sees 0, 1, 2 of 2 frames.
    Catches: --shutter parsed but not passed on (every frame a still), a progress bar counting samples."""
    out = tmp_path / "open"
    assert cli(scene_file, "--frames", 2, "-o", out, "--shutter", 0.5, "--spp", 8) == 0
    scene = io.load_scene(scene_file)
    for k, t in enumerate((0.0, 1.0)):
        frame = io.read_image(out / f"frame_000{k}.exr")[..., :3]
        np.testing.assert_array_equal(frame, animate.render_frame(scene, t, 0.5, spp=8, seed=0))
    assert not np.array_equal(io.read_image(out / "frame_0000.exr")[..., :3],
                              animate.render_frame(scene, 0.0, 0.0, spp=8, seed=0))
    seen = []
    settings = animate.Settings(scene=str(scene_file), frames=2, spp=2)
    animate.render_animation(scene, tmp_path / "p", settings, [0, 1], progress=lambda d, n: seen.append((d, n)))
    assert seen == [(0, 2), (1, 2), (2, 2)]


def test_a_rasterized_frame_with_an_open_shutter_averages_stills_over_the_interval(scene_file):
    """--raster with a shutter: the mean of 8 stills at the midpoints of equal sub-intervals of [t, t + S].
    Catches: the rasterizer's frame taken at t only (the shutter ignored), sub-intervals off by half a step."""
    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    scene = io.load_scene(scene_file)
    renderer = raster.Renderer(from_mitsuba(scene))
    frame = animate.render_frame(scene, 0.2, 0.4, raster="phong", renderer=renderer)
    stills = [renderer.render("phong", "bsdf", time=0.2 + (j + 0.5) * 0.05) for j in range(8)]
    np.testing.assert_allclose(frame, np.mean(stills, axis=0), rtol=1e-6, atol=1e-7)
    assert np.abs(frame - renderer.render("phong", "bsdf", time=0.2)).max() > 1e-3


# --- resume and the scene's files ------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]

#: The growing sphere as a PLY mesh whose BSDF lives in an included file: three files a frame depends on.
SPLIT_SCENE = SCENE.replace('<shape type="sphere">', '<shape type="ply"><string name="filename" value="ball.ply"/>'
                            ).replace("""        <bsdf type="diffuse">
            <texture type="timevarying" name="reflectance">
                <float name="start" value="0.05"/><float name="end" value="0.95"/>
                <string name="curve" value="smoothstep"/>
            </texture>
        </bsdf>
""", '        <ref id="skin"/>\n').replace('<default name="spp" value="4"/>',
                                           '<default name="spp" value="4"/>\n    <include filename="skin.xml"/>')
SKIN = """<scene version="3.0.0"><bsdf type="diffuse" id="skin">
    <texture type="timevarying" name="reflectance"><float name="start" value="0.05"/>
        <float name="end" value="{end}"/></texture></bsdf></scene>
"""


@pytest.fixture
def split_scene(tmp_path):
    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "ball.ply").write_bytes((ROOT / "scenes" / "meshes" / "icosphere2.ply").read_bytes())
    (folder / "skin.xml").write_text(SKIN.format(end=0.95))
    (folder / "growing.xml").write_text(SPLIT_SCENE)
    return folder


def test_resume_refuses_frames_of_an_edited_scene_mesh_or_included_file(split_scene, tmp_path, capsys):
    """After the scene file, its mesh or its included XML was edited, --resume refuses in one line naming the
    file (nothing touched); --force renders anew; an untouched file rewritten with the same bytes still resumes.
    Catches: a manifest that compares only the settings and the path, so frames of the old scene are kept
    and mixed with new ones (the edit is invisible in the settings)."""
    scene, out = split_scene / "growing.xml", tmp_path / "frames"
    assert cli(scene, "--frames", 2, "-o", out, "--spp", 2) == 0
    manifest = json.loads((out / "animation.json").read_text())
    assert sorted(Path(p).name for p in manifest["inputs"]) == ["ball.ply", "growing.xml", "skin.xml"]
    # Negative control: the same bytes written again (a new mtime) are no edit.
    for name in ("ball.ply", "skin.xml", "growing.xml"):
        (split_scene / name).write_bytes((split_scene / name).read_bytes())
    capsys.readouterr()
    assert cli(scene, "--frames", 2, "-o", out, "--spp", 2, "--resume") == 0
    assert "wrote 0 frame(s)" in capsys.readouterr().out
    before = mtimes(out)
    edits = {"skin.xml": lambda p: p.write_text(SKIN.format(end=0.5)),
             "ball.ply": lambda p: p.write_bytes((ROOT / "scenes" / "meshes" / "icosphere3.ply").read_bytes()),
             "growing.xml": lambda p: p.write_text(p.read_text().replace('value="16"', 'value="8"'))}
    for name, edit in edits.items():
        original = (split_scene / name).read_bytes()
        edit(split_scene / name)
        assert cli(scene, "--frames", 2, "-o", out, "--spp", 2, "--resume") == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "rendered from other file contents" in err, err
        assert f"{name}' was edited" in err and "use --force" in err, err
        assert mtimes(out) == before
        (split_scene / name).write_bytes(original)
    edits["skin.xml"](split_scene / "skin.xml")
    assert cli(scene, "--frames", 2, "-o", out, "--spp", 2, "--force") == 0
    assert all(mtimes(out)[n] > before[n] for n in before)
    assert cli(scene, "--frames", 2, "-o", out, "--spp", 2, "--resume") == 0  # the new manifest matches


def test_a_manifest_without_content_hashes_is_not_resumed(scene_file, tmp_path, capsys):
    """A manifest written before the hashes were recorded cannot show the frames match the scene: refused.
    Catches: a missing 'inputs' entry read as 'nothing changed'."""
    out = tmp_path / "frames"
    assert cli(scene_file, "--frames", 1, "-o", out, "--spp", 2) == 0
    manifest = json.loads((out / "animation.json").read_text())
    del manifest["inputs"]
    (out / "animation.json").write_text(json.dumps(manifest))
    capsys.readouterr()
    assert cli(scene_file, "--frames", 1, "-o", out, "--spp", 2, "--resume") == 2
    assert "records no content hashes" in capsys.readouterr().err


#: Samples per pixel of the interrupted run's frames: enough that a frame renders for seconds, so the SIGINT
#: sent after the first frame lands inside ``mi.render`` of the second.
SLOW_SPP = 200_000


def test_ctrl_c_during_a_frame_render_is_interrupted_exit_130_and_keeps_the_finished_frames(scene_file, tmp_path):
    """SIGINT to a real ``mitsuba-shade animate`` while a frame renders: 'interrupted', exit 130, the finished
    frame kept, no partial frame. Catches: the signal's exit status or message lost, a half-written frame.
    (Here the interrupt mostly arrives unwrapped; the wrapped form is the next test's.)"""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "frames"
    process = subprocess.Popen([sys.executable, "-m", "mitsuba_shade.cli", "animate", str(scene_file), "--frames",
                                "3", "-o", str(out), "--spp", str(SLOW_SPP), "--resolution", "8x8"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "frame_0000.png").exists() and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)
        time.sleep(0.5)  # into the second frame's render
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, stderr
    assert "mitsuba-shade: interrupted" in stderr and "unexpected" not in stderr and "Traceback" not in stderr
    assert sorted(p.name for p in out.iterdir()) == ["animation.json", "frame_0000.exr", "frame_0000.png"]


def test_a_ctrl_c_that_drjit_wrapped_during_a_frame_is_interrupted_exit_130(scene_file, tmp_path, monkeypatch,
                                                                          capsys):
    """The second frame's render raises Ctrl-C inside a real Dr.Jit custom op (as ``mi.render`` does, Dr.Jit
    re-raises it as ``RuntimeError: drjit.custom(...)``): 'interrupted', exit 130, the first frame kept.
    Catches: that RuntimeError reported as 'unexpected RuntimeError' with exit 1."""
    import drjit as dr

    class Interrupted(dr.CustomOp):
        def eval(self, x):
            raise KeyboardInterrupt

    render_frame, calls = animate.render_frame, []

    def interrupted_second_frame(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            dr.custom(Interrupted, dr.llvm.ad.Float(1.0))
        return render_frame(*args, **kwargs)

    monkeypatch.setattr(animate, "render_frame", interrupted_second_frame)
    out = tmp_path / "frames"
    assert cli(scene_file, "--frames", 3, "-o", out, "--spp", 2) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "mitsuba-shade: interrupted" and "unexpected" not in err
    assert sorted(p.name for p in out.iterdir()) == ["animation.json", "frame_0000.exr", "frame_0000.png"]


def test_strip_labels_read_each_frames_time():
    """frame_strip with times: each frame under the bitmap text of ``t = T`` (two decimals), drawn at a scale
    that fits the frame. Catches: a label of the wrong time or format, text cut off by too large a font, a
    strip whose frames are shifted by the band. Negative control: without times the strip is the bare frames."""
    from mitsuba_shade.raster import strip as strips

    frames = [np.full((30, 120, 3), 0.25 * (k + 1), np.float32) for k in range(3)]
    times = (0.0, 0.5, 1.0)
    made = animate.frame_strip(frames, times)
    scale = max(1, min(animate.STRIP_LABEL_MAX_SCALE, 120 // (animate.STRIP_LABEL_CHARS * (strips.GLYPH_W + 1) + 4)))
    assert scale == 2
    band = made.shape[0] - 30
    for slot, (frame, t) in enumerate(zip(frames, times)):
        cell = made[:, slot * 122: slot * 122 + 120]
        np.testing.assert_array_equal(cell[band:], frame)
        mask = strips.text_mask(f"t = {t:.2f}", scale)
        assert mask.shape[1] <= 120  # the whole label fits
        lit = cell[:band, :, 0] == strips.TEXT_VALUE
        assert lit.sum() == mask.sum()
        rows, cols = np.nonzero(lit)
        found = lit[rows.min(): rows.min() + mask.shape[0], cols.min(): cols.min() + mask.shape[1]]
        assert found.shape == mask.shape and (found == mask).sum() >= 0.99 * mask.size
    bare = animate.frame_strip(frames)
    assert bare.shape == (30, 3 * 120 + 2 * 2, 3)
