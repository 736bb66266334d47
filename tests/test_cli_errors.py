"""Every user error of every command: one line ``mitsuba-shade: error: ...`` on stderr naming
the thing and the fix, exit status 2, and no work done before the check.

Each case below was a traceback, a runaway allocation, a multi-line message or a full
render followed by a traceback before these checks existed (named per case).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import drjit as dr
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main
from mitsuba_shade.compare import verify

ROOT = Path(__file__).resolve().parents[1]
HAS_CUDA = dr.has_backend(dr.JitBackend.CUDA)

# (command line, fragment of the message). {scene}: the tiny scene, {tmp}: a scratch folder,
# {file}: a regular file there, {dir}: a folder there named like an image.
CASES = [
    # Was: ImportError traceback from Dr.Jit.
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--variant", "nosuch"], "--variant 'nosuch' is not a variant"),
    # Was: ImportError traceback (CUDA backend not initialized) on a machine without CUDA.
    pytest.param(["render", "{scene}", "-o", "{tmp}/x.exr", "--variant", "cuda_ad_rgb"], "needs a CUDA GPU",
                 marks=pytest.mark.skipif(HAS_CUDA, reason="this machine has CUDA: the variant works")),
    # Was: the scene loaded and the render died with a Dr.Jit size mismatch traceback.
    (["render", "{scene}", "-o", "{tmp}/x.exr", "-D", "res_x=0"], "film's 'width' is 0 (set by -D res_x=0)"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "-D", "res_x=-2"], "film's 'width' is -2 (set by -D res_x=-2)"),
    # Was: Tensor() invalid size traceback after setting the film.
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "65536x65536"], "needs about"),
    # Was: accepted, and a ~100 GB allocation attempt.
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "30000x30000"], "smaller --resolution"),
    # Was: MemoryError traceback (the list of passes); 1e13 built a list of 10^9 passes first.
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--spp", "1000000000000000"], "--spp: must be from 1 to 4294967295"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--spp", "10000000000000"], "--spp: must be from 1 to"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--spp", "-3"], "--spp: must be from 1 to"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--spp", "nan"], "--spp: expected an integer"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--seed", "-1"], "--seed: must be from 0 to"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--seed", "99999999999"], "--seed: must be from 0 to"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "nanxnan"], "expects WxH"),
    (["render", "{scene}", "-o", "{tmp}/x.exr", "--resolution=-4x4"], "between 1x1"),
    # Was: a Dr.Jit "exceeds the limit of 2^32 entries" traceback.
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--ssaa", "16", "--resolution", "4096x4096"], "--ssaa"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--ssaa", "0"], "--ssaa: must be from 1 to 16"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--ssaa", "2.5"], "--ssaa: expected an integer"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--crease-angle", "nan"], "--crease-angle: must be a finite"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--crease-angle", "-1"], "--crease-angle must be in [0, 180]"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--compare", "--spp", "0"], "--spp: must be from 1"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--shading", "wireframe"], "invalid choice: 'wireframe'"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--compare", "--resolution", "30000x30000"], "needs about"),
    # Was: "TypeError: 'float' object is not subscriptable" from inside the rasterizer.
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--variant", "scalar_rgb"], "needs a JIT variant"),
    # Was: a traceback from Mitsuba's render ("No integrator specified!").
    (["render", "{tmp}/nointegrator.xml", "-o", "{tmp}/x.exr"], "has no integrator; add one"),
    # Was: "Could not promote type 'mitsuba.Color1f' to 'mitsuba.Color3f'" traceback.
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--variant", "llvm_ad_mono"], "needs an RGB JIT variant"),
    # Was: rendered fully, then a traceback from the writer.
    (["render", "{scene}", "-o", "/sys/out.png"], "cannot write in '/sys'"),
    (["render", "{scene}", "-o", "{file}/out.png"], "is not a folder (it is a file)"),
    (["raster", "{scene}", "-o", "{file}/sub/out.png"], "is not a folder (it is a file)"),
    (["render", "{scene}", "-o", "{dir}"], "is a directory"),
    # Was: "does not exist" for a directory.
    (["render", "{tmp}", "-o", "{tmp}/x.exr"], "is a directory; give the path of a Mitsuba XML scene"),
    (["render", "{tmp}/missing.xml", "-o", "{tmp}/x.exr"], "does not exist"),
    (["render", "/dev/null", "-o", "{tmp}/x.exr"], "'/dev/null' is not a regular file"),
    # Was: an empty -o silently meant the default output beside the scene.
    (["render", "{scene}", "-o", ""], "-o/--output is empty"),
    (["raster", "{scene}", "-o", "{tmp}/x.exr", "--resolution", "65536x65536"], "use a smaller resolution"),
    # Was: rendered every scene, then FileExistsError.
    (["demo", "--scenes", "{tmp}/scenes", "-o", "{file}", "--spp", "1"], "output folder '{file}' is a file"),
    (["demo", "--scenes", "{tmp}/scenes", "-o", "/sys/demo", "--spp", "1"], "cannot write in '/sys'"),
    (["demo", "--scenes", "{tmp}/missing", "-o", "{tmp}/demo"], "--scenes '{tmp}/missing' does not exist"),
    (["demo", "--scenes", "{file}", "-o", "{tmp}/demo"], "is not a folder"),
    (["demo", "--scenes", "{tmp}/scenes", "-o", "{tmp}/demo", "--spp", "0"], "--spp: must be from 1"),
    # Was: ran the whole battery, then PermissionError.
    (["verify", "--plugin", "toon", "--json", "/sys/v.json"], "cannot write in '/sys'"),
    (["verify", "--plugin", "toon", "--json", "{file}/v.json"], "is not a folder"),
    (["verify", "--plugin", "toon", "--variant", "nosuch"], "is not a variant"),
    (["verify", "--plugin", "blinn"], "invalid choice: 'blinn'"),
    (["lobes", "phong", "-o", "/sys/lobes.png"], "cannot write in '/sys'"),
    (["lobes", "phong", "-o", "{tmp}/x.png", "--theta", "nan"], "must be in [0, 90)"),
    (["lobes", "phong", "-o", "{tmp}/x.png", "--theta", "-10"], "must be in [0, 90)"),
    (["lobes", "phong", "-o", "{tmp}/x.png", "--theta", ",".join(["1"] * 9)], "at most 8 angles"),
    (["lobes", "phong", "-o", "{tmp}/x.png", "--variant", "nosuch"], "is not a variant"),
    # Was: usage line + error line.
    (["render", "{scene}", "--bogus"], "unrecognized arguments: --bogus (see 'mitsuba-shade render --help')"),
    (["render"], "required: scene (see 'mitsuba-shade render --help')"),
    (["nosuchcommand"], "invalid choice: 'nosuchcommand'"),
    ([], "required: COMMAND (see 'mitsuba-shade --help')"),
]


@pytest.fixture
def places(tmp_path, tiny_scene):
    scene = tiny_scene()
    text = scene.read_text()
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "tiny.xml").write_text(text)
    without_integrator = re.sub(r"<integrator.*?</integrator>", "", text)
    assert without_integrator != text
    (tmp_path / "nointegrator.xml").write_text(without_integrator)
    regular = tmp_path / "regular.txt"
    regular.write_text("not a folder")
    (tmp_path / "folder.exr").mkdir()
    return {"scene": scene, "tmp": tmp_path, "file": regular, "dir": tmp_path / "folder.exr"}


@pytest.fixture
def no_work(monkeypatch):
    """Record any scene load, render or verification: an error must come before all of them."""
    calls = []

    def forbidden(name):
        def record(*args, **kwargs):
            calls.append(name)
            raise AssertionError(f"{name} ran before the error was found")
        return record

    monkeypatch.setattr(io, "render", forbidden("io.render"))
    monkeypatch.setattr(verify, "run_checks", forbidden("verify.run_checks"))
    return calls


@pytest.mark.parametrize("args, message", CASES)
def test_user_error_is_one_line_exit_2_before_any_work(args, message, places, no_work, capsys):
    args = [a.format(**places) for a in args]
    status = main(args)
    captured = capsys.readouterr()
    assert status == 2, captured.err
    assert captured.err.startswith("mitsuba-shade: error: "), captured.err
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err, captured.err  # one line
    assert message.format(**places) in captured.err
    assert no_work == []  # refused before any render or check ran
    assert not (places["tmp"] / "x.exr").exists() and not (places["tmp"] / "x.png").exists()
    # No temporary file left anywhere in the scratch folder.
    assert not [p for p in places["tmp"].rglob("*") if ".tmp" in p.name]


def test_help_still_prints_the_full_help(capsys):
    assert main(["render", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: mitsuba-shade render") and "--spp" in out and "--force" in out
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("render", "demo", "lobes", "raster", "verify"):
        assert command in out


def test_llvm_error_is_one_line_with_one_prefix(tmp_path):
    """The LLVM guard's message started with its own 'mitsuba-shade:' and spanned several lines;
    main printed it after a second prefix."""
    env = dict(os.environ, DRJIT_LIBLLVM_PATH="/nonexistent/libLLVM.so")
    code = ("import sys; from mitsuba_shade.cli import main; "
            f"sys.exit(main(['render', {str(ROOT / 'scenes' / 'phong_vs_roughplastic.xml')!r}, "
            f"'-o', {str(tmp_path / 'x.png')!r}]))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 2, result.stderr
    # Dr.Jit's C library prints its own diagnostics to the same stderr first ("jit_find_library():
    # Unable to load ..."); ours is the last line, once prefixed, one line.
    ours = [line for line in result.stderr.splitlines() if "mitsuba-shade" in line]
    assert len(ours) == 1 and result.stderr.count("mitsuba-shade:") == 1, result.stderr
    assert ours[0].startswith("mitsuba-shade: error: ") and "LLVM" in ours[0]
    assert result.stderr.splitlines()[-1] == ours[0]
    assert not (tmp_path / "x.png").exists()


def test_one_line_collapses_and_strips_prefixes():
    from mitsuba_shade.commands._common import one_line

    assert one_line(RuntimeError("mitsuba-shade: needs LLVM.\nFix:\n  - do this")) == "needs LLVM. Fix: - do this"
    assert one_line(ValueError("")) == "ValueError"


def test_an_unexpected_exception_is_still_one_line(places, monkeypatch, capsys):
    """A bug (here: a broken rasterizer) prints one line naming the exception, exit status 1."""
    from mitsuba_shade.raster import api

    def broken(self, *args, **kwargs):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(api.Renderer, "render", broken)
    assert main(["raster", str(places["scene"]), "-o", str(places["tmp"] / "r.exr")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unexpected ZeroDivisionError: division by zero" in err
    assert "MITSUBA_SHADE_DEBUG=1" in err
