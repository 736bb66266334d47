"""The output policy under faults and concurrency, the lazy passes and memory estimate of
``io.render``, the progress bar, and the plugin registry's once-per-variant work."""

import io as stdio
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.commands._common import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
EXE = str(Path(sys.executable).parent / "mitsuba-shade")

@pytest.fixture
def scene_file(tiny_scene):
    return tiny_scene()


def leftovers(folder):
    """Temporary files of the writer (or of the probe of check_output) left in ``folder``."""
    return [p.name for p in Path(folder).iterdir() if ".tmp" in p.name or "probe" in p.name]


# --- atomic output ----------------------------------------------------------------------

def test_a_users_file_with_the_old_temp_name_is_never_touched(tmp_path):
    """The writer used the fixed name .NAME.tmp.EXT and silently overwrote (then renamed) it."""
    mine = tmp_path / ".out.tmp.exr"
    mine.write_bytes(b"my own file")
    io.write_image(tmp_path / "out.exr", np.full((2, 2, 3), 0.5, np.float32))
    assert mine.read_bytes() == b"my own file"
    assert io.read_image(tmp_path / "out.exr").mean() == pytest.approx(0.5)


@pytest.mark.parametrize("fault", [RuntimeError, KeyboardInterrupt])
def test_an_interrupted_write_leaves_no_temp_file_and_keeps_the_old_one(tmp_path, fault):
    """Ctrl-C during the write left a complete hidden temp file behind."""
    target = tmp_path / "out.png"
    target.write_bytes(b"previous")
    with pytest.raises(fault):
        with io.atomic_output(target, force=True) as tmp:
            assert tmp.parent == tmp_path and tmp.name.endswith(".png") and tmp.exists()
            tmp.write_bytes(b"half")
            raise fault()
    assert target.read_bytes() == b"previous"
    assert leftovers(tmp_path) == []


def test_temp_names_are_unique_and_keep_the_extension(tmp_path):
    with io.atomic_output(tmp_path / "a.exr", force=True) as first, io.atomic_output(tmp_path / "a.exr") as second:
        assert first != second and first.suffix == second.suffix == ".exr"
        first.write_bytes(b"1")
        second.write_bytes(b"2")
        # the inner writer publishes first ...
    assert (tmp_path / "a.exr").read_bytes() == b"1"  # ... and with force the last writer wins, whole
    assert leftovers(tmp_path) == []


def test_a_target_created_meanwhile_is_kept_without_force(tmp_path):
    """A second writer that finds the target created during its work refuses, as without --force."""
    target = tmp_path / "out.exr"
    with pytest.raises(io.InputError, match="created by another process.*force=True"):
        with io.atomic_output(target) as tmp:
            tmp.write_bytes(b"mine")
            target.write_bytes(b"theirs")  # another process published first
    assert target.read_bytes() == b"theirs"
    assert leftovers(tmp_path) == []


def test_published_files_get_the_usual_permissions(tmp_path):
    io.write_image(tmp_path / "p.png", np.zeros((2, 2, 3), np.float32))
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "p.png").stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_check_output_refuses_unwritable_targets_and_leaves_nothing(tmp_path):
    regular = tmp_path / "file.txt"
    regular.write_text("x")
    with pytest.raises(io.InputError, match="is not a folder"):
        io.check_output(regular / "deeper" / "out.exr")
    with pytest.raises(io.InputError, match="cannot write in '/sys'"):
        io.check_output("/sys/out.exr")
    assert io.check_output(tmp_path / "new" / "sub" / "out.exr") == tmp_path / "new" / "sub" / "out.exr"
    assert not (tmp_path / "new").exists()  # checked, not created
    assert leftovers(tmp_path) == []


def _concurrent_renders(scene_file, out, n, force):
    command = [EXE, "render", str(scene_file), "-o", str(out), "--spp", "1"] + (["--force"] if force else [])
    processes = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(n)]
    return [(p.wait(timeout=120), p.stderr.read()) for p in processes]


@pytest.mark.parametrize("force", [False, True])
def test_concurrent_renders_to_one_path(scene_file, tmp_path, force):
    """Several ``render`` processes write the same output at once. Before: the fixed temp name
    made most of them die with FileNotFoundError and left unreadable EXRs.

    Without --force exactly one wins (status 0), the others refuse (status 2, one line), either
    at the start (the file exists) or at publication (it appeared meanwhile). With --force all
    succeed. Either way the final file is a complete image and no temp file is left."""
    out = tmp_path / "same.exr"
    results = _concurrent_renders(scene_file, out, 3, force)
    statuses = sorted(status for status, _ in results)
    if force:
        assert statuses == [0, 0, 0], results
    else:
        assert statuses == [0, 2, 2], results
        for status, err in results:
            if status == 2:
                assert err.startswith("mitsuba-shade: error: output") and "--force" in err and err.count("\n") == 1
    image = io.read_image(out)
    assert image.shape == (16, 16, 3) and np.isfinite(image).all() and image.max() > 0
    assert leftovers(tmp_path) == []


# --- io.render: lazy passes, memory estimate ----------------------------------------------

class _Stop(Exception):
    pass


def test_passes_are_produced_lazily(scene_file):
    """10^15 spp: the list of passes used to be built up front (MemoryError before any work).
    Now the first pass renders and reports progress at once."""
    import mitsuba as mi

    scene = mi.load_file(str(scene_file))
    seen = []

    def progress(done, total):
        seen.append((done, total))
        raise _Stop

    with pytest.raises(_Stop):
        io.render(scene, spp=10**15, progress=progress)
    assert seen and seen[0][1] == 10**15 and 1 <= seen[0][0] < 10**15
    passes = io.render_passes(10, 4)
    assert not isinstance(passes, (list, tuple)) and list(passes) == [4, 4, 2]


def test_render_refuses_what_does_not_fit_before_rendering(scene_file, monkeypatch):
    import mitsuba as mi

    scene = mi.load_file(str(scene_file))
    io.set_film_size(scene, (20000, 20000))
    with pytest.raises(io.InputError, match=r"20000x20000 render .* needs about [\d.,]+ GiB.*smaller resolution"):
        io.render(scene, spp=1)
    # The budget is documented and can be changed: a tiny one refuses even a small render ...
    monkeypatch.setenv(io.MEMORY_BUDGET_ENV, "1M")
    io.set_film_size(scene, (256, 256))
    with pytest.raises(io.InputError, match="budget of 1 MiB"):
        io.render(scene, spp=1)
    # ... a large one lets a big render through to Dr.Jit's hard limit, still refused in one line.
    monkeypatch.setenv(io.MEMORY_BUDGET_ENV, "100T")
    io.set_film_size(scene, (60000, 60000))
    with pytest.raises(io.InputError, match="2\\^32 entries"):
        io.render(scene, spp=1)
    monkeypatch.setenv(io.MEMORY_BUDGET_ENV, "lots")
    with pytest.raises(io.InputError, match="MITSUBA_SHADE_MEMORY_BUDGET='lots' is not a size"):
        io.memory_budget()


def test_memory_budget_default_is_half_the_physical_memory(monkeypatch):
    monkeypatch.delenv(io.MEMORY_BUDGET_ENV, raising=False)
    physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    assert io.memory_budget() == int(physical * 0.5)
    monkeypatch.setenv(io.MEMORY_BUDGET_ENV, "2G")
    assert io.memory_budget() == 2 << 30


def test_the_estimate_is_above_the_measured_peak():
    """The estimate must not be optimistic: the resident memory that a 1024x1024, 1 spp
    ``io.render`` adds (sampled every millisecond from /proc while it runs, in a fresh process
    whose kernels were compiled on a 16x16 film first) stays below it. An estimate that counted
    bits for bytes (a sixth of it, below the measured growth) fails."""
    script = textwrap.dedent(f"""
        import os, threading, time, mitsuba_shade, mitsuba as mi
        from mitsuba_shade import io
        mi.set_variant("llvm_ad_rgb")
        scene = mi.load_file({str(ROOT / "scenes" / "phong_vs_roughplastic.xml")!r})
        io.set_film_size(scene, (16, 16))
        io.render(scene, spp=1)
        page = os.sysconf("SC_PAGE_SIZE")
        def resident():
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * page
        samples, stop = [], threading.Event()
        def sample():
            while not stop.is_set():
                samples.append(resident())
                time.sleep(0.001)
        io.set_film_size(scene, (1024, 1024))
        before = resident()
        sampler = threading.Thread(target=sample)
        sampler.start()
        io.render(scene, spp=1)
        samples.append(resident())
        stop.set()
        sampler.join()
        print(len(samples), max(samples) - before)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    count, grown = (int(v) for v in result.stdout.split()[-2:])
    estimate = io.render_memory(1024, 1024, 1)
    assert count > 10 and 0 < grown < estimate, (count, grown, estimate)


# --- progress bar ---------------------------------------------------------------------------

def test_progress_bar_shows_progress_and_stays_on_success():
    out = stdio.StringIO()
    with ProgressBar("render", file=out, enabled=True) as bar:
        for done in (1, 2, 4):
            bar(done, 4)
    text = out.getvalue()
    assert "render" in text and "4/4" in text and text.endswith("\n")


def test_progress_bar_is_erased_before_an_error_message():
    """An error in the middle of a render is printed on a clean line, not glued to the bar."""
    out = stdio.StringIO()
    with pytest.raises(io.InputError):
        with ProgressBar("render", file=out, enabled=True) as bar:
            bar(1, 4)
            raise io.InputError("boom")
    text = out.getvalue()
    assert "1/4" in text and "\n" not in text
    assert text.endswith("\r") and text.rsplit("\r", 2)[-2].strip() == ""  # the bar's line is blanked


def test_no_progress_bar_when_stderr_is_not_a_terminal(scene_file, tmp_path, capsys):
    from mitsuba_shade.cli import main

    assert main(["render", str(scene_file), "-o", str(tmp_path / "o.exr")]) == 0
    assert capsys.readouterr().err == ""  # logs and captured output stay clean


# --- registry --------------------------------------------------------------------------------

def test_plugin_modules_run_once_per_used_variant_and_plugin():
    """Importing mitsuba_shade while another variant is active, then switching back and forth:
    each plugin module is executed once per variant that instantiates it, never for a variant
    or plugin that is not used."""
    script = textwrap.dedent("""
        import mitsuba_shade
        import mitsuba as mi
        from mitsuba_shade import _registry
        calls = []
        original = _registry._load_fresh
        _registry._load_fresh = lambda name: calls.append((mi.variant(), name.rsplit(".", 1)[1])) or original(name)
        mi.set_variant("scalar_rgb")
        mi.set_variant("llvm_ad_rgb")
        mi.set_variant("scalar_rgb")
        mi.set_variant("llvm_ad_rgb")
        for _ in range(2):
            mi.load_dict({"type": "phong"})
        mitsuba_shade.register("llvm_ad_rgb")
        assert isinstance(mi.load_dict({"type": "phong"}), mitsuba_shade.plugin_class("phong"))
        print(calls)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[('llvm_ad_rgb', 'phong')]"
