"""
Shading frequencies and Mach bands
==================================

For a lecture on the classic pipeline: the same low-polygon sphere shaded by
the classic model (ambient + Lambert + Blinn-Phong highlight) once per face
(flat), once per vertex with the colour interpolated (Gouraud) and once per
fragment with the normal interpolated (Phong). The profile along one
scanline shows why the eye sees bands: flat shading is a staircase, Gouraud
shading is continuous but its slope jumps at every edge (the eye's lateral
inhibition exaggerates such kinks: Mach bands), Phong shading is smooth.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np
import trimesh

from mitsuba_shade import raster
from mitsuba_shade.compare.plotting import srgb

mi.set_variant("llvm_ad_rgb")

SIZE = 200
ROW = SIZE // 2 + 10  # the scanline of the profile

mesh = raster.mesh_from_trimesh(trimesh.creation.icosphere(subdivisions=1), "sphere", use_normals=True)
camera = raster.Camera.look_at([0, 0, 3.4], [0, 0, 0], [0, 1, 0], 40.0, SIZE, SIZE)
light = raster.Light("point", [-3.0, 2.0, 3.0], [1.0, 1.0, 1.0])
material = raster.Material(kd=np.array([0.7, 0.7, 0.7]), ks=np.array([0.3, 0.3, 0.3]), shininess=30.0)
scene = raster.RasterScene([mesh], [material], [light], camera, ambient=np.full(3, 0.05),
                           background=np.zeros(3))
renderer = raster.Renderer(scene)
images = {shading: renderer.render(shading, "classic") for shading in ("flat", "gouraud", "phong")}

# %%
# The three frames, and the luminance along the marked scanline with its
# slope: steps (flat), slope jumps (Gouraud), a smooth curve (Phong).
fig, axes = plt.subplots(2, 3, figsize=(10, 6.2), gridspec_kw={"height_ratios": [1.2, 1]})
weights = np.array([0.2126, 0.7152, 0.0722])
for j, (shading, image) in enumerate(images.items()):
    axes[0, j].imshow(srgb(image))
    axes[0, j].axhline(ROW, color="tab:red", lw=0.8)
    axes[0, j].set_title(f"{shading} frequency, classic model", fontsize=10)
    axes[0, j].set_axis_off()
    luminance = image[ROW] @ weights
    covered = luminance > 0
    x = np.arange(SIZE)[covered]
    axes[1, j].plot(x, luminance[covered], color="k", lw=1, label="luminance")
    axes[1, j].plot(x[1:], 10 * np.diff(luminance[covered]), color="tab:blue", lw=0.8, label="10 x slope")
    axes[1, j].set_xlabel("pixel along the red scanline")
    axes[1, j].set_ylim(-0.3, 1.0)
    axes[1, j].grid(alpha=0.3)
axes[1, 0].legend(fontsize=8, loc="lower left")
fig.suptitle("one sphere of 80 triangles at the three frequencies")
fig.tight_layout()
