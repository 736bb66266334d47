"""
Inverse rendering: fit-image with the rasterizer and with prb
=============================================================

One unknown, the roughness ``alpha`` of a gold ``cooktorrance`` sphere, is
recovered from a picture of it, twice with :func:`mitsuba_shade.fit_image.fit`
(what ``mitsuba-shade fit-image`` runs): once through the differentiable
rasterizer (``renderer="raster"``, the ``bsdf`` model at Phong frequency,
noise-free, a few milliseconds per step) and once through Mitsuba's path
replay backpropagation (``renderer="prb"``, Monte Carlo: a new seed every
step). Each is given a target rendered by its own renderer at the true
``alpha = 0.15`` and starts from ``alpha = 0.45``; both use Adam.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np

from mitsuba_shade import fit_image, raster
from mitsuba_shade.compare.plotting import srgb

mi.set_variant("llvm_ad_rgb")

SIZE, ITERATIONS = 48, 30  # small: the gallery runs on every docs build
TRUTH, START = 0.15, 0.45
KEY = "sphere.bsdf.alpha.value"


def scene(alpha, spp=16):
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "prb", "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "sphere": {"type": "sphere",
                   "bsdf": {"type": "cooktorrance", "alpha": alpha, "material": "Au"}},
        "light": {"type": "point", "position": [2.0, 2.0, 3.0], "intensity": 20.0},
        "fill": {"type": "point", "position": [-3.0, -1.0, 3.0], "intensity": 12.0},
        "sky": {"type": "constant", "radiance": 0.25},
    })


# %%
# The targets: the rasterizer's image of the true scene, and a path-traced
# one at many samples per pixel.
targets = {"raster": raster.render(scene(TRUTH), "phong", "bsdf"),
           "prb": np.asarray(mi.render(scene(TRUTH, spp=256), seed=1_000_003), dtype=np.float32)[..., :3]}

results = {}
for renderer, target in targets.items():
    start = scene(START)
    results[renderer] = fit_image.fit(start, target, [KEY], iterations=ITERATIONS, lr=0.03, renderer=renderer,
                                      spp=8, seed=0)
    fitted = results[renderer].values[KEY][0]
    print(f"{renderer:6s}: alpha {START} -> {fitted:.4f} (truth {TRUTH}) in {results[renderer].seconds:.1f} s, "
          f"best iteration {results[renderer].best_iteration}")

# %%
# Target, the fitted scene rendered like its target, and the loss of each renderer.
fitted_images = {"raster": raster.render(scene(results["raster"].values[KEY][0]), "phong", "bsdf"),
                 "prb": np.asarray(mi.render(scene(results["prb"].values[KEY][0], spp=256), seed=1_000_003),
                                   dtype=np.float32)[..., :3]}
fig, axes = plt.subplots(2, 3, figsize=(9, 6))
for row, (renderer, result) in enumerate(results.items()):
    axes[row, 0].imshow(srgb(targets[renderer]))
    axes[row, 0].set_title(f"{renderer}: target (alpha {TRUTH})", fontsize=9)
    axes[row, 1].imshow(srgb(fitted_images[renderer]))
    axes[row, 1].set_title(f"{renderer}: fitted alpha {result.values[KEY][0]:.3f}", fontsize=9)
    for ax in axes[row, :2]:
        ax.set_axis_off()
    axes[row, 2].semilogy(np.arange(1, len(result.losses) + 1), result.losses)
    axes[row, 2].set_title(f"{renderer}: loss per iteration", fontsize=9)
    axes[row, 2].set_xlabel("iteration")
    axes[row, 2].grid(alpha=0.3)
fig.suptitle(f"fit_image.fit from alpha {START}: rasterizer (top) and prb (bottom)")
fig.tight_layout()
