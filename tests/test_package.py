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
    env = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    env.update(env_updates or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=env, timeout=timeout)


# --- registration ----------------------------------------------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral", "llvm_ad_mono"])
def test_every_loader_resolves_the_plugin(variant, tmp_path):
    mi.set_variant(variant)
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
    mi.set_variant("llvm_ad_rgb")
    mitsuba_shade.register()
    mitsuba_shade.register("llvm_ad_rgb")
    assert mitsuba_shade.plugin_class("phong").__name__ == "PhongBSDF"
    assert isinstance(mi.load_dict({"type": "phong"}), mitsuba_shade.plugin_class("phong"))


def test_unknown_plugin_name_is_a_clear_error():
    mi.set_variant("llvm_ad_rgb")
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
    assert "needs a working LLVM" in result.stderr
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
                     "mitsuba_shade/compare/bsdf_checks.py"]:
        assert required in names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "mitsuba-shade = mitsuba_shade.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()
    assert not any(n.startswith("plugins/") for n in names)
