"""
The rasterizer's array API, without a scene file
================================================

A mesh from trimesh, a camera and a light: the rasterizer renders them at the
three shading frequencies, and each frame is a NumPy array ``(h, w, 3)
float32`` of linear radiance, as nvdiffrast and PyTorch3D users expect. No
XML, no ``mi.Scene``: only the BSDF is a Mitsuba object (here our ``phong``
plugin), evaluated by the ``bsdf`` model at each frequency's shading points.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np
import trimesh

from mitsuba_shade import raster
from mitsuba_shade.compare.plotting import srgb

mi.set_variant("llvm_ad_rgb")

SIZE = 160  # pixels: small, the gallery is run on every docs build

# %%
# The inputs: a coarse icosphere (320 triangles, so that flat and Gouraud
# shading show their facets), a camera looking at it, one point light.
mesh = raster.mesh_from_trimesh(trimesh.creation.icosphere(subdivisions=2), "sphere", use_normals=True)
camera = raster.Camera.look_at([0, 0, 3.6], [0, 0, 0], [0, 1, 0], 40.0, SIZE, SIZE)
light = raster.Light("point", [2.5, 2.5, 3.0], [14.0, 14.0, 14.0])
bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.25, 0.15]},
                     "specular_reflectance": 0.35, "exponent": 40.0})
scene = raster.RasterScene([mesh], [raster.Material(bsdf=bsdf)], [light], camera,
                           background=np.full(3, 0.05))
renderer = raster.Renderer(scene)

# %%
# One frame per frequency: where the BSDF is evaluated (per face, per
# vertex with the colour interpolated, per fragment with the normal
# interpolated). Each is a plain array.
images = {shading: renderer.render(shading, "bsdf") for shading in ("flat", "gouraud", "phong")}
for shading, image in images.items():
    print(f"{shading:8s} {image.shape} {image.dtype}  mean radiance {image.mean():.4f}")

fig, axes = plt.subplots(1, 3, figsize=(9, 3.3))
for ax, (shading, image) in zip(axes, images.items()):
    ax.imshow(srgb(image))
    ax.set_title(f"{shading} frequency, bsdf model", fontsize=10)
    ax.set_axis_off()
fig.suptitle("raster.Renderer(scene).render(shading, 'bsdf'): (160, 160, 3) float32 each")
fig.tight_layout()
