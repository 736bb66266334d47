"""The ``mitsuba-shade raster`` command: outputs, no-overwrite policy, errors as exit status 2."""

import mitsuba_shade  # noqa: F401
import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main

SCENE = "scenes/phong_vs_roughplastic.xml"
#: Tiny image and few samples: the command's plumbing is under test, not the picture.
SMALL = ["--resolution", "48x27", "-D", "spp=4"]


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch, request):
    monkeypatch.chdir(request.config.rootpath)


def test_raster_writes_an_image(tmp_path):
    out = tmp_path / "r.exr"
    assert main(["raster", SCENE, "-o", str(out), "--shading", "gouraud", "--model", "classic", "--ssaa", "2"]
                + SMALL) == 0
    image = io.read_image(out)
    assert image.shape == (27, 48, 3)
    assert np.isfinite(image).all() and image.max() > 0


#: Mean |raster - path traced| allowed for the demo scene at 48x27 and 4 spp (measured: 0.012;
#: the traced image's own mean is 0.064, so a black raster misses it by far).
COMPARE_TOL = 0.03


def test_compare_writes_the_path_traced_render_and_the_difference(tmp_path):
    out = tmp_path / "r.exr"  # EXR: float32, so the difference can be checked exactly
    assert main(["raster", SCENE, "-o", str(out), "--compare", "--spp", "4"] + SMALL) == 0
    raster_image, traced, diff = (io.read_image(tmp_path / name) for name in ("r.exr", "r.pt.exr", "r.diff.exr"))
    assert raster_image.shape == traced.shape == diff.shape == (27, 48, 3)
    # Close to the traced render (same scene, same view) ...
    assert np.abs(raster_image - traced).mean() < COMPARE_TOL
    # ... with a tolerance that has teeth: a black image (an empty raster, or a camera looking
    # away) is rejected by the same bound; the old bound of 0.1 accepted it.
    black = np.zeros_like(traced)
    assert np.abs(black - traced).mean() > COMPARE_TOL
    assert np.abs(raster_image - black).mean() > COMPARE_TOL
    # The difference image is |raster - traced| of the two images written (a swapped or signed
    # difference, or one against the wrong image, fails).
    np.testing.assert_allclose(diff, np.abs(raster_image - traced), atol=1e-6)
    assert diff.max() > 0


def test_existing_output_is_refused_before_work_and_kept(tmp_path, capsys):
    out = tmp_path / "r.exr"
    out.write_bytes(b"keep me")
    assert main(["raster", SCENE, "-o", str(out)] + SMALL) == 2
    assert out.read_bytes() == b"keep me"
    assert "--force" in capsys.readouterr().err
    assert main(["raster", SCENE, "-o", str(out), "--force"] + SMALL) == 0
    assert out.read_bytes() != b"keep me"


def test_existing_compare_output_is_refused(tmp_path):
    (tmp_path / "r.diff.exr").write_bytes(b"old")
    assert main(["raster", SCENE, "-o", str(tmp_path / "r.exr"), "--compare"] + SMALL) == 2
    assert not (tmp_path / "r.exr").exists()


@pytest.mark.parametrize("args,message", [
    (["--ssaa", "0"], "--ssaa"),
    (["--crease-angle", "270"], "--crease-angle"),
    (["--resolution", "0x10"], "--resolution"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, message):
    assert main(["raster", SCENE, "-o", str(tmp_path / "r.exr")] + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_unsupported_shape_is_a_one_line_error(tmp_path, capsys):
    scene = tmp_path / "cyl.xml"
    scene.write_text('<scene version="3.0.0"><sensor type="perspective"/><emitter type="point"/>'
                     '<shape type="cylinder" id="tube"/></scene>')
    assert main(["raster", str(scene), "-o", str(tmp_path / "r.exr")]) == 2
    assert "tube" in capsys.readouterr().err
