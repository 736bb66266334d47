"""
Regression renders in your own pytest suite
===========================================

The ``mitsuba_shade`` pytest plugin (installed with the package, entry point
``pytest11``) gives any project the fixture ``render_regression``:
``render_regression.check(scene)`` renders the scene in independent batches
and compares it with its stored reference by a per-pixel Welch test, so
Monte Carlo noise passes and a real change fails. The reference lives beside
the test module (``test_x.py`` -> ``test_x/NAME.exr``), in
pytest-regressions' conventions: ``--force-regen`` writes it.

Below, a small project is written into a scratch folder and its suite is run
three times, as a developer would: to create the reference, to compare with
it, and after a change to the material, which the test catches.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np

from mitsuba_shade.compare.plotting import srgb

mi.set_variant("llvm_ad_rgb")

TEST_FILE = textwrap.dedent('''
    import mitsuba as mi

    ALPHA = {alpha}

    def scene():
        return {{
            "type": "scene", "integrator": {{"type": "path", "max_depth": 3}},
            "sensor": {{"type": "perspective", "fov": 30,
                        "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0],
                                                                   up=[0, 1, 0]),
                        "film": {{"type": "hdrfilm", "width": 32, "height": 32}}}},
            "sphere": {{"type": "sphere", "bsdf": {{"type": "cooktorrance", "alpha": ALPHA,
                                                   "material": "Au"}}}},
            "light": {{"type": "point", "position": [2, 2, 3], "intensity": 20}},
            "sky": {{"type": "constant", "radiance": 0.2}},
        }}

    def test_gold_sphere(mitsuba_variant, render_regression):
        render_regression.check(mi.load_dict(scene()), spp=64, batches=8)
''')

project = Path(tempfile.mkdtemp(prefix="mitsuba-shade-gallery-"))
test_file = project / "test_render.py"


def run_suite(alpha, *flags):
    test_file.write_text(TEST_FILE.format(alpha=alpha))
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "--mitsuba-variants=llvm_ad_rgb", f"--basetemp={project / 'tmp'}", *flags, str(test_file)],
                          cwd=project, capture_output=True, text=True)
    print(f"$ pytest {' '.join(flags)}  (alpha = {alpha})  -> exit status {done.returncode}")
    for line in done.stdout.splitlines():
        if line.startswith("render_regression:") or line.startswith("  ") and "reference" in line \
                or " in " in line and ("passed" in line or "failed" in line):
            print("   ", line.strip()[:200])
    return done.returncode


# %%
# First run with ``--force-regen``: the reference is written and the test
# fails once, saying so. Then the same scene passes; then a rougher material
# (alpha 0.1 -> 0.3) fails.
created = run_suite(0.1, "--force-regen")
same = run_suite(0.1)
changed = run_suite(0.3)
assert (created, same, changed) == (1, 0, 1), "the regression test did not behave as documented"

# %%
# The stored reference (mean of the batches) and, from the failing run, the
# obtained image the fixture wrote into the test's ``tmp_path``.
reference = np.asarray(mi.Bitmap(str(project / "test_render" / "test_gold_sphere_llvm_ad_rgb_.exr")))
obtained = sorted((project / "tmp").rglob("*.obtained.exr"))
p_map = sorted((project / "tmp").rglob("*.p_value.png"))
panels = [("reference (alpha 0.1)", srgb(reference[..., :3]))]
if obtained:
    panels.append(("obtained after the change\n(alpha 0.3)", srgb(np.asarray(mi.Bitmap(str(obtained[0])))[..., :3])))
if p_map:
    panels.append(("-log10 p, blue at the\nper-test level", np.asarray(mi.Bitmap(str(p_map[0])))))
fig, axes = plt.subplots(1, len(panels), figsize=(3.0 * len(panels), 3.5), squeeze=False)
for ax, (title, image) in zip(axes[0], panels):
    ax.imshow(image, interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()
fig.suptitle("render_regression: the reference and the rejected render")
fig.tight_layout(rect=(0, 0, 1, 0.9))
shutil.rmtree(project)
