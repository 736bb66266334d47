"""Packaging, registration across variants, and the LLVM guard."""

import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade
from mitsuba_shade import _llvm

ROOT = Path(__file__).resolve().parents[1]
PHONG_XML = '<bsdf version="3.0.0" type="phong"><float name="exponent" value="12"/></bsdf>'
# The system LLVM that aborts Mitsuba (Debian 12); the test using it runs where it exists.
DEBIAN_LLVM15 = Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")


def run_python(code: str, env_updates=None, timeout=120):
    """Run ``code`` in a fresh interpreter of this environment, without the caller's LLVM choice."""
    env = {k: v for k, v in os.environ.items() if k not in ("DRJIT_LIBLLVM_PATH", "MITSUBA_SHADE_LLVM_HOOK")}
    env.update(env_updates or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=env, timeout=timeout)


# --- registration ----------------------------------------------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral", "llvm_ad_mono"], indirect=True)
def test_every_loader_resolves_the_plugin(variant, tmp_path):
    scene_file = tmp_path / "bsdf.xml"
    inner = PHONG_XML.replace(' version="3.0.0"', "")
    scene_file.write_text(f'<scene version="3.0.0"><bsdf type="twosided" id="b">{inner}</bsdf>'
                          '<shape type="sphere"><ref id="b"/></shape></scene>')
    assert "PhongBSDF" in str(mi.load_string(PHONG_XML))
    assert "PhongBSDF" in str(mi.load_dict({"type": "phong"}))
    nested = mi.load_dict({"type": "twosided", "material": {"type": "phong"}})
    assert "PhongBSDF" in str(nested)
    for parallel in (False, True):
        scene = mi.load_file(str(scene_file), parallel=parallel)
        assert "PhongBSDF" in str(scene.shapes()[0].bsdf())


def test_switching_variants_back_and_forth():
    for variant in ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral", "llvm_ad_rgb", "scalar_rgb"]:
        mi.set_variant(variant)
        bsdf = mi.load_dict({"type": "phong"})
        assert isinstance(bsdf, mi.BSDF)  # mi.BSDF of the variant now active
        assert isinstance(bsdf, mitsuba_shade.plugin_class("phong", variant))


def test_registering_twice_is_harmless():
    mitsuba_shade.register()
    mitsuba_shade.register("llvm_ad_rgb")
    assert mitsuba_shade.plugin_class("phong").__name__ == "PhongBSDF"
    assert isinstance(mi.load_dict({"type": "phong"}), mitsuba_shade.plugin_class("phong"))


def test_unknown_plugin_name_is_a_clear_error():
    with pytest.raises(KeyError, match="known"):
        mitsuba_shade.plugin_class("blinnphong")


def test_variant_set_before_import():
    # drjit is imported before mitsuba_shade here, so the LLVM choice is the user's.
    result = run_python(f"""
        import mitsuba as mi
        mi.set_variant("scalar_rgb")
        import mitsuba_shade
        print(mi.load_string('{PHONG_XML}'))
        mi.set_variant("llvm_ad_rgb")
        print(mi.load_dict({{"type": "phong"}}))
    """, {"DRJIT_LIBLLVM_PATH": _llvm.bundled_libllvm() or ""})
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("PhongBSDF") == 2


def test_import_alone_makes_llvm_render_work():
    result = run_python("""
        import mitsuba_shade, mitsuba as mi, numpy as np
        mi.set_variant("llvm_ad_rgb")
        scene = mi.load_dict(mi.cornell_box())
        print(float(np.mean(mi.render(scene, spp=1))))
    """)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.strip()) > 0


# --- import order: the start-up hook ---------------------------------------------------

NATURAL_ORDER = """
    import os
    print("LLVM:", os.environ.get("DRJIT_LIBLLVM_PATH"))
    import mitsuba as mi            # before mitsuba_shade: the order most users write
    import numpy as np
    import mitsuba_shade
    try:
        mi.set_variant("llvm_ad_rgb")
    except mitsuba_shade.LLVMUnavailableError as e:
        print("REFUSED:", e)
        raise SystemExit(3)
    scene = mi.load_dict(mi.cornell_box())
    print("MEAN:", float(np.mean(mi.render(scene, spp=1))))
    print("PLUGIN:", type(mi.load_dict({"type": "phong"})).__name__)
"""


def _printed(stdout: str, tag: str) -> str:
    return next(line.split(": ", 1)[1] for line in stdout.splitlines() if line.startswith(tag + ":"))


def test_mitsuba_imported_first_renders_with_the_bundled_llvm():
    # Without the .pth hook, drjit (imported by mitsuba) loads the system's
    # default LLVM before mitsuba_shade can choose: on Debian 12 that is LLVM 15,
    # refused below, elsewhere none at all.
    result = run_python(NATURAL_ORDER)
    assert result.returncode == 0, result.stdout + result.stderr
    assert Path(_printed(result.stdout, "LLVM")).resolve() == Path(_llvm.bundled_libllvm()).resolve()
    assert float(_printed(result.stdout, "MEAN")) > 0
    assert _printed(result.stdout, "PLUGIN") == "PhongBSDF"


def test_without_the_hook_the_natural_order_is_a_one_line_error_naming_the_fix():
    # Negative control of the test above: the same script with the hook turned
    # off, where the system LLVM is too old or missing, is refused (never an
    # abort), in one line that names the import order and the variable.
    result = run_python(NATURAL_ORDER, {"MITSUBA_SHADE_LLVM_HOOK": "0"})
    assert _printed(result.stdout, "LLVM") == "None"
    if result.returncode == 0:  # a machine whose default LLVM is recent enough
        assert float(_printed(result.stdout, "MEAN")) > 0
        return
    assert result.returncode == 3, result.stderr  # an abort would be -6
    message = _printed(result.stdout, "REFUSED")
    assert "import mitsuba_shade before drjit/mitsuba" in message and "DRJIT_LIBLLVM_PATH" in message
    assert len([line for line in result.stdout.splitlines() if line.strip()]) == 2  # LLVM: and REFUSED:


def test_hook_is_installed_and_finds_the_bundled_llvm():
    import site

    import _mitsuba_shade_llvm_hook as hook

    site_dirs = site.getsitepackages() + [site.getusersitepackages()]
    assert any((Path(d) / "mitsuba_shade_llvm.pth").is_file() for d in site_dirs)
    assert Path(hook.bundled_libllvm_near(site_dirs)).resolve() == Path(_llvm.bundled_libllvm()).resolve()
    assert hook.bundled_libllvm_near(["/nonexistent"]) is None


def test_hook_keeps_the_users_choice():
    result = run_python("""
        import os
        print("LLVM:", os.environ.get("DRJIT_LIBLLVM_PATH"))
    """, {"DRJIT_LIBLLVM_PATH": "/my/own/libLLVM.so"})
    assert _printed(result.stdout, "LLVM") == "/my/own/libLLVM.so"


# --- the LLVM guard -------------------------------------------------------------------

GUARD_SCRIPT = """
    import mitsuba_shade, mitsuba as mi
    try:
        mitsuba_shade.set_variant("llvm_ad_rgb")
    except mitsuba_shade.LLVMUnavailableError as e:
        print("GUARD:", e)
    try:
        mi.set_variant("llvm_ad_rgb")  # Mitsuba's own ImportError, or ours from the variant callback
    except (mitsuba_shade.LLVMUnavailableError, ImportError) as e:
        print("PLAIN:", type(e).__name__)
    mi.set_variant("scalar_rgb")
    print("SCALAR:", mi.load_dict({"type": "phong"}))
"""


def test_missing_llvm_is_an_exception_naming_the_fix():
    result = run_python(GUARD_SCRIPT, {"DRJIT_LIBLLVM_PATH": "/nonexistent/libLLVM.so"})
    assert result.returncode == 0, result.stderr
    assert "GUARD:" in result.stdout and "could not load a libLLVM" in result.stdout
    assert "DRJIT_LIBLLVM_PATH" in result.stdout and "scalar_rgb" in result.stdout
    assert "PLAIN:" in result.stdout
    assert "SCALAR:" in result.stdout


@pytest.mark.skipif(not DEBIAN_LLVM15.exists(), reason="needs Debian 12's LLVM 15 to reproduce the abort")
def test_llvm15_is_refused_instead_of_aborting():
    result = run_python(GUARD_SCRIPT, {"DRJIT_LIBLLVM_PATH": str(DEBIAN_LLVM15)})
    assert result.returncode == 0, result.stderr  # an abort would be -6
    assert "LLVM 15" in result.stdout and "aborts the process" in result.stdout


def test_cli_reports_a_missing_llvm_and_exits_2(tmp_path):
    result = run_python(f"""
        import sys
        from mitsuba_shade.cli import main
        sys.exit(main(["render", "{ROOT / 'scenes' / 'phong_vs_roughplastic.xml'}", "-o", "{tmp_path / 'x.png'}"]))
    """, {"DRJIT_LIBLLVM_PATH": "/nonexistent/libLLVM.so"})
    assert result.returncode == 2
    # one line, one prefix: the message is made for "mitsuba-shade: error: ..."
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].count("mitsuba-shade:") == 1, result.stderr
    assert "needs a working LLVM" in lines[0] and "variant scalar_rgb" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_bundled_llvm_is_found_and_recent():
    path = _llvm.bundled_libllvm()
    assert path is not None and Path(path).is_file()
    assert _llvm.llvm_problem() is None  # this process loaded it through the package


# --- packaging --------------------------------------------------------------------------

def test_wheel_contains_plugins_as_subpackage(tmp_path):
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                             "-q", "-w", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    wheel = next(tmp_path.glob("mitsuba_shade-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for required in ["mitsuba_shade/plugins/phong.py", "mitsuba_shade/brdf/phong.py", "mitsuba_shade/cli.py",
                     "mitsuba_shade/compare/bsdf_checks.py", "_mitsuba_shade_llvm_hook.py",
                     "mitsuba_shade_llvm.pth"]:
        assert required in names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "mitsuba-shade = mitsuba_shade.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()
    assert not any(n.startswith("plugins/") for n in names)
    assert zipfile.ZipFile(wheel).read("mitsuba_shade_llvm.pth").decode().strip() == "import _mitsuba_shade_llvm_hook"
