"""View transforms of PNGs (OpenColorIO studio config): the curve, the metadata, the flags, and that EXRs stay linear."""

import sys
from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade import io, tone
from mitsuba_shade.cli import main

pytest.importorskip("PyOpenColorIO")

#: A linear grey ramp spanning shadows to a highlight 16x brighter than diffuse white.
RAMP = np.array([[[0.0] * 3, [0.18] * 3, [1.0] * 3, [4.0] * 3, [16.0] * 3]], np.float32)


def test_aces_rolls_highlights_off_where_standard_clips():
    """A clipped flat-white highlight (the faults of paint_drying's disc): ACES keeps 4 and 16 apart and below 1;
    the negative control, the un-tone-mapped view, clips both to 1."""
    aces = tone.ViewTransform("aces").apply(RAMP)[0, :, 0]
    standard = tone.ViewTransform("standard").apply(RAMP)[0, :, 0]
    assert np.all(np.diff(aces) > 0) and aces[-1] < 1.0 and aces[-1] - aces[-2] > 0.01
    assert standard[-1] == standard[-2] == 1.0
    # standard is the sRGB encoding: 0.18 -> 0.4614 (the sRGB OETF), the same as Mitsuba's own conversion
    assert standard[1] == pytest.approx(1.055 * 0.18 ** (1 / 2.4) - 0.055, abs=2e-3)


def test_exposure_is_stops_before_the_curve():
    """--exposure 1 must equal doubling the linear image (not a display-side gain)."""
    once = tone.ViewTransform("aces", 1.0).apply(RAMP)
    doubled = tone.ViewTransform("aces", 0.0).apply(RAMP * 2)
    assert np.allclose(once, doubled, atol=1e-6)
    assert not np.allclose(once, tone.ViewTransform("aces").apply(RAMP), atol=1e-3)


def test_bad_view_and_exposure_are_refused():
    with pytest.raises(tone.ToneError, match="not one of"):
        tone.ViewTransform("filmic")
    with pytest.raises(tone.ToneError, match="finite"):
        tone.ViewTransform("aces", float("nan"))


def test_png_records_its_transform_and_exr_stays_linear(tmp_path):
    """A PNG without a record of its transform cannot be told apart from a plain sRGB one; an EXR written with a
    view must be byte-for-byte the linear data (no tone curve leaks into data)."""
    image = np.tile(RAMP, (4, 1, 1))
    aces = io.write_image(tmp_path / "a.png", image, view=tone.ViewTransform("aces", 0.5))
    plain = io.write_image(tmp_path / "p.png", image)
    recorded = tone.png_transform(aces)
    assert "ACES 2.0 - SDR 100 nits (Rec.709)" in recorded and "sRGB - Display" in recorded and "+0.5" in recorded
    assert tone.png_transform(plain) == tone.PLAIN_SRGB
    exr = io.write_image(tmp_path / "a.exr", image, view=tone.ViewTransform("aces", 3.0))
    assert np.array_equal(io.read_image(exr), image)
    # and the two PNGs differ where it matters: the 16x highlight is not white under ACES
    assert io.read_image(aces)[0, 4, 0] < 0.99 and io.read_image(plain)[0, 4, 0] == 1.0


def test_render_view_and_exposure_flags(tiny_scene, tmp_path):
    """--view/--exposure reach the PNG (recorded, and brighter with +2 stops); the EXR of the same render ignores them."""
    scene = tiny_scene()
    base, bright, std = (tmp_path / f"{n}.png" for n in ("base", "bright", "std"))
    assert main(["render", str(scene), "-o", str(base)]) == 0
    assert main(["render", str(scene), "-o", str(bright), "--exposure", "2"]) == 0
    assert main(["render", str(scene), "-o", str(std), "--view", "standard"]) == 0
    assert "ACES" in tone.png_transform(base) and "exposure +2" in tone.png_transform(bright)
    assert "Un-tone-mapped" in tone.png_transform(std)
    assert io.read_image(bright).mean() > io.read_image(base).mean() + 0.02
    exr_a, exr_b = tmp_path / "a.exr", tmp_path / "b.exr"
    assert main(["render", str(scene), "-o", str(exr_a)]) == 0
    assert main(["render", str(scene), "-o", str(exr_b), "--exposure", "5", "--view", "standard"]) == 0
    assert np.array_equal(io.read_image(exr_a), io.read_image(exr_b))


@pytest.mark.parametrize("flag", [["--view", "filmic"], ["--exposure", "nan"]])
@pytest.mark.parametrize("command", ["render", "raster"])
def test_bad_picture_flags_exit_2_before_work(tiny_scene, tmp_path, capsys, flag, command):
    out = tmp_path / "o.png"
    assert main([command, str(tiny_scene()), "-o", str(out), *flag]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists()


def test_without_opencolorio_a_png_is_refused_in_one_line(tiny_scene, tmp_path, capsys, monkeypatch):
    """Without the `tone` extra the command must name it, not raise an ImportError traceback; EXR still works."""
    monkeypatch.setitem(sys.modules, "PyOpenColorIO", None)  # import fails as if not installed
    monkeypatch.setattr(tone, "_PROCESSORS", {})
    out = tmp_path / "o.png"
    assert main(["render", str(tiny_scene()), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "mitsuba-shade[tone]" in err and "Traceback" not in err and not out.exists()
    assert main(["render", str(tiny_scene()), "-o", str(tmp_path / "o.exr")]) == 0
