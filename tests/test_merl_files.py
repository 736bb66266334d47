"""MERL files: the five defects refused with one message naming the file and the defect (through
the reader, the plugin, `mitsuba-shade merl info` and a scene render), and the writers
(`merl.write`, `merl.tabulate`, `mitsuba-shade merl tabulate`) with the output policy."""

import os

import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import merl
from mitsuba_shade.brdf import merl as merl_math
from mitsuba_shade.cli import main

HEADER = np.asarray(merl_math.DIMENSIONS, dtype="<i4").tobytes()
PLANES_BYTES = merl.FILE_BYTES - merl.HEADER_BYTES

#: defect -> (how the bytes are made, the words the message must contain)
DEFECTS = {
    "short": "wrong size: 5 bytes, too short for the 12-byte header",
    "trailing": "wrong size: 34,992,020 bytes, 8 more than",
    "dimensions": "wrong dimensions 90 x 90 x 360 in the header",
    "truncated": "truncated: 1,012 bytes, but its 90 x 90 x 180 header needs 34,992,012",
    "nan": "2 NaN or Inf entries, the first in the G plane at theta_h index 0, theta_d index 0, phi_d index 7",
    "negative": "all entries are negative: the table holds no data",
    "blue_negative": "all entries of the B plane are negative",
    # Was: converted to float32 as inf, so the render had Inf/NaN pixels.
    "huge": "1 entry too large for the renderer's float32",
}


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    """defect -> path of a file with that defect (and "good": a valid one)."""
    folder = tmp_path_factory.mktemp("merl_bad")
    planes = np.full((3, merl_math.SAMPLE_COUNT), 150.0, dtype="<f8")
    good = HEADER + planes.tobytes()
    nan = planes.copy()
    nan[1, 7] = np.nan
    nan[2, 100] = np.inf
    blue = planes.copy()
    blue[2] = -1.0
    huge = planes.copy()
    huge[0, 5] = 1e300
    contents = {
        "good": good,
        "short": HEADER[:5],
        "trailing": good + b"\0" * 8,
        "dimensions": np.asarray([90, 90, 360], dtype="<i4").tobytes() + planes.tobytes(),
        "truncated": good[:1012],
        "nan": HEADER + nan.tobytes(),
        "negative": HEADER + np.full_like(planes, -1.0).tobytes(),
        "blue_negative": HEADER + blue.tobytes(),
        "huge": HEADER + huge.tobytes(),
    }
    paths = {}
    for name, data in contents.items():
        paths[name] = folder / f"{name}.binary"
        paths[name].write_bytes(data)
    return paths


def test_the_good_file_reads(bad_files):
    # The negative control of every defect below: the same bytes without the defect are accepted,
    # with the channel scales applied (150 / 1500 = 0.1 for red).
    table = merl.read(bad_files["good"])
    assert table.values.shape == (90, 90, 180, 3)
    np.testing.assert_allclose(table.values[0, 0, 0], [0.1, 0.115, 0.166], rtol=1e-6)
    assert table.data_fraction() == 1.0


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_reader_names_file_and_defect(bad_files, defect):
    with pytest.raises(merl.MERLFileError) as info:
        merl.read(bad_files[defect])
    assert str(info.value).startswith(f"MERL file '{bad_files[defect]}': ")
    assert DEFECTS[defect] in str(info.value)


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_plugin_refuses_at_load(bad_files, defect):
    # Never a crash or a NaN render: the plugin's constructor refuses the file.
    with pytest.raises(Exception) as info:
        mi.load_dict({"type": "merl", "filename": str(bad_files[defect])})
    assert f"MERL file '{bad_files[defect]}'" in str(info.value) and DEFECTS[defect] in str(info.value)


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_cli_info_is_one_line_exit_2(bad_files, defect, capsys):
    assert main(["merl", "info", str(bad_files[defect])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mitsuba-shade: error: MERL file ")
    assert DEFECTS[defect] in err


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_cli_render_of_a_scene_with_a_bad_file(bad_files, defect, tmp_path, capsys):
    # The scene names the file relative to itself; the render refuses before any pixel.
    scene = tmp_path / "scene.xml"
    os.symlink(bad_files[defect], tmp_path / "table.binary")
    scene.write_text("""<scene version="3.0.0">
        <integrator type="path"/>
        <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
            <integer name="height" value="8"/></film></sensor>
        <emitter type="constant"/>
        <shape type="sphere"><bsdf type="merl"><string name="filename" value="table.binary"/></bsdf></shape>
    </scene>""")
    assert main(["render", str(scene), "-o", str(tmp_path / "out.exr")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mitsuba-shade: error: could not load scene")
    assert "MERL file" in err and DEFECTS[defect] in err and "Traceback" not in err
    assert not (tmp_path / "out.exr").exists()


def test_cli_render_of_the_good_file_works(bad_files, tmp_path, capsys):
    # Negative control of the render refusals: the good table renders, finite.
    scene = tmp_path / "scene.xml"
    scene.write_text(f"""<scene version="3.0.0">
        <integrator type="path"/>
        <sensor type="perspective">
            <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
            <film type="hdrfilm"><integer name="width" value="8"/>
            <integer name="height" value="8"/></film>
            <sampler type="independent"><integer name="sample_count" value="4"/></sampler></sensor>
        <emitter type="constant"/>
        <shape type="sphere"><bsdf type="merl"><string name="filename" value="{bad_files['good']}"/></bsdf></shape>
    </scene>""")
    assert main(["render", str(scene), "-o", str(tmp_path / "out.exr")]) == 0
    image = np.array(mi.Bitmap(str(tmp_path / "out.exr")))
    assert np.isfinite(image).all() and image.max() > 0


@pytest.mark.parametrize("params,message", [
    ({}, "merl: parameter 'filename' is missing"),
    ({"filename": "/nonexistent/x.binary"}, "MERL file '/nonexistent/x.binary': does not exist"),
    ({"filename": "GOOD", "interpolation": "cubic"}, "merl: parameter 'interpolation' is 'cubic'; allowed: "
                                                      "trilinear, nearest"),
])
def test_bad_parameters(bad_files, params, message):
    params = {k: str(bad_files["good"]) if v == "GOOD" else v for k, v in params.items()}
    with pytest.raises(Exception, match=message):
        mi.load_dict({"type": "merl", **params})


def test_folder_is_not_a_file(tmp_path, capsys):
    assert main(["merl", "info", str(tmp_path)]) == 2
    assert f"MERL file '{tmp_path}': is not a file" in capsys.readouterr().err


# --- writing ------------------------------------------------------------------------

def test_write_read_round_trip(tmp_path):
    # What write stores, read returns (float32 of the values), no data (negative) kept as no data.
    rng = np.random.default_rng(2)
    values = rng.uniform(0, 3, (merl_math.SAMPLE_COUNT, 3))
    values[::1000] = -0.5
    path = merl.write(tmp_path / "t.binary", values)
    assert path.stat().st_size == merl.FILE_BYTES
    back = merl.read(path).values.reshape(-1, 3)
    np.testing.assert_allclose(back[values >= 0], values[values >= 0], rtol=1e-6)
    assert np.all(back[values < 0] == -1)


def test_a_huge_file_is_refused_unread(tmp_path, capsys):
    """A 1 TiB sparse file with a valid header: one line 'wrong size', exit status 2, nothing read.

    Before the fix the reader read the whole file into memory first (here a MemoryError
    traceback at once; a file that fits in memory, read in full before being refused).
    """
    path = tmp_path / "huge.binary"
    with open(path, "wb") as out:
        out.write(HEADER)
        out.truncate(2 ** 40)
    assert main(["merl", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wrong size: 1,099,511,627,776 bytes" in err, err


def test_plugin_sees_a_table_rewritten_within_one_mtime_tick(tmp_path):
    """A table replaced (atomically, same size) and given the old mtime: the plugin reads the new one.

    Before the fix the plugin's cache was keyed by (path, size, mtime) only and returned the old
    table; an atomic rewrite makes a new inode, which the key now includes.
    """
    path = merl.write(tmp_path / "t.binary", np.full((merl_math.SAMPLE_COUNT, 3), 0.1))
    first = path.stat()
    wi = wo = np.array([[0.0, 0.0, 1.0]], np.float32)

    def f_normal():
        from mitsuba_shade.compare import bsdf_checks as bc

        return bc.evaluate(mi.load_dict({"type": "merl", "filename": str(path)}), wi, wo)["eval"][0, 0]

    assert f_normal() == pytest.approx(0.1, rel=1e-5)
    merl.write(path, np.full((merl_math.SAMPLE_COUNT, 3), 0.2), force=True)
    os.utime(path, ns=(first.st_atime_ns, first.st_mtime_ns))  # the same tick as the first write
    assert path.stat().st_size == first.st_size and path.stat().st_mtime_ns == first.st_mtime_ns
    assert f_normal() == pytest.approx(0.2, rel=1e-5)


def test_tabulate_refuses_before_any_work(tmp_path):
    # Existing output without force: refused, the file untouched; a wrong suffix refused;
    # scalar variants refused (1.46M Python evaluations), naming the variant to use.
    bsdf = mi.load_dict({"type": "diffuse"})
    existing = tmp_path / "a.binary"
    existing.write_bytes(b"keep")
    with pytest.raises(merl.InputError, match="exists; pass force=True"):
        merl.tabulate(bsdf, existing)
    assert existing.read_bytes() == b"keep"
    with pytest.raises(merl.InputError, match="must end in one of .binary"):
        merl.tabulate(bsdf, tmp_path / "a.exr")
    merl.tabulate(bsdf, existing, force=True)
    table = merl.read(existing)
    # diffuse: f = 0.5 / pi wherever both directions are above the surface
    np.testing.assert_allclose(table.values[table.has_data], 0.5 / np.pi, rtol=1e-5)
    np.testing.assert_allclose(merl.normal_incidence_albedo(table), 0.5, rtol=2e-3)
    mi.set_variant("scalar_rgb")
    with pytest.raises(merl.InputError, match="needs an RGB JIT variant .* not 'scalar_rgb'"):
        merl.tabulate(mi.load_dict({"type": "diffuse"}), tmp_path / "b.binary")
    assert not (tmp_path / "b.binary").exists()


def test_cli_tabulate_writes_what_tabulate_writes(tmp_path, capsys):
    # The command and the library give the same bytes; the second run without --force refuses.
    out = tmp_path / "cli.binary"
    assert main(["merl", "tabulate", "roughconductor:alpha=0.2,material=Au", "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    library = merl.tabulate(mi.load_dict({"type": "roughconductor", "alpha": 0.2, "material": "Au"}),
                            tmp_path / "lib.binary")
    assert out.read_bytes() == library.read_bytes()
    assert main(["merl", "tabulate", "roughconductor:alpha=0.2", "-o", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert out.read_bytes() == library.read_bytes()
    assert main(["merl", "info", str(out)]) == 0
    assert "90 x 90 x 180" in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["merl", "tabulate", "phong:exponent=-1", "-o", "{tmp}/x.binary"], "phong: parameter 'exponent' is -1"),
    (["merl", "tabulate", "phong", "-o", "{tmp}/x.exr"], "must end in one of .binary"),
    (["merl", "tabulate", "phong", "-o", "{tmp}/x.binary", "--variant", "scalar_rgb"], "needs a JIT variant"),
    (["merl", "tabulate", "phong", "-o", "{tmp}/x.binary", "--variant", "llvm_ad_mono"], "needs an RGB JIT"),
    (["merl", "tabulate", "phong:exponent", "-o", "{tmp}/x.binary"], "'exponent' is not name=value"),
    # Zero at every sample: before the fix, written as a black table with exit 0 (a black diffuse
    # evaluates to 0 everywhere; conductor is a delta lobe only).
    (["merl", "tabulate", "diffuse:reflectance=0", "-o", "{tmp}/x.binary"], "evaluates to 0 at every one"),
    # Mitsuba's roughconductor takes alpha=nan (and evaluates to 0): the one spec parser refuses it first.
    (["merl", "tabulate", "roughconductor:alpha=nan", "-o", "{tmp}/x.binary"], "is nan"),
    (["merl", "tabulate", "conductor", "-o", "{tmp}/x.binary"], "a delta-only or black BSDF"),
    (["merl", "tabulate", "nosuch:a=1", "-o", "{tmp}/x.binary"], "could not load BSDF 'nosuch:a=1'"),
    (["merl", "tabulate", "phong"], "the following arguments are required: -o/--output"),
    (["merl", "info"], "the following arguments are required: FILE.binary"),
    (["merl"], "the following arguments are required: ACTION"),
])
def test_cli_errors(args, message, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mitsuba-shade: error: ") and message in err, err
    assert not (tmp_path / "x.binary").exists()
