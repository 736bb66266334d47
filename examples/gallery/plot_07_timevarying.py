"""
A time-varying material and its animation
=========================================

The ``timevarying`` texture makes any parameter of any BSDF a function of
time: ``start + (end - start) * phi(t')`` with ``t' = clamp(R(x) t - O(x), 0, 1)``,
a curve ``phi`` (linear, smoothstep, sigmoid or a table) and optional rate and
offset maps, so that different places change at different times. Mitsuba
gives each camera ray a time (the sensor's shutter), so one scene renders
every frame.

Here a fruit ripens from green to red: the ``diffuse_reflectance`` of a
``phong`` sphere is a sigmoid in time whose offset is a checkerboard, so
half of the skin ripens later. :func:`mitsuba_shade.animate.render_frame`
renders each frame (path traced, small); :func:`mitsuba_shade.animate.write_video`
writes the GIF, as ``mitsuba-shade animate SCENE --frames N -o out.gif`` does.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np

from mitsuba_shade import animate
from mitsuba_shade.compare.plotting import srgb

mi.set_variant("llvm_ad_rgb")

SIZE, SPP, FRAMES = 96, 16, 6  # small: the gallery runs on every docs build

scene = mi.load_dict({
    "type": "scene", "integrator": {"type": "path", "max_depth": 3},
    "sensor": {"type": "perspective", "fov": 30,
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0.6, 4], target=[0, 0, 0], up=[0, 1, 0]),
               "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"}},
               "sampler": {"type": "independent", "sample_count": SPP}},
    "fruit": {"type": "sphere", "bsdf": {
        "type": "phong", "exponent": 60.0, "specular_reflectance": 0.15,
        "diffuse_reflectance": {
            "type": "timevarying", "curve": "sigmoid", "steepness": 10.0,
            "start": {"type": "rgb", "value": [0.15, 0.45, 0.08]},  # unripe green
            "end": {"type": "rgb", "value": [0.65, 0.06, 0.04]},    # ripe red
            "rate": 1.5,
            # where the checkerboard is 0.5, ripening starts later
            "offset": {"type": "checkerboard", "color0": 0.0, "color1": 0.5,
                       "to_uv": mi.ScalarTransform3f().scale([4, 2])}}}},
    "light": {"type": "point", "position": [2.0, 3.0, 3.0], "intensity": 25.0},
    "sky": {"type": "constant", "radiance": 0.3},
})

# %%
# The frames, t from 0 to 1 (the sensor's shutter is moved to each time).
times = animate.frame_times(FRAMES)
frames = [animate.render_frame(scene, t, spp=SPP, seed=k) for k, t in enumerate(times)]
fig, axes = plt.subplots(1, FRAMES, figsize=(1.8 * FRAMES, 2.3))
for ax, t, frame in zip(axes, times, frames):
    ax.imshow(srgb(frame))
    ax.set_title(f"t = {t:.2f}", fontsize=9)
    ax.set_axis_off()
fig.suptitle("a timevarying diffuse_reflectance: sigmoid in time, a checkerboard offset")
fig.tight_layout()

# %%
# The animation as a looping GIF (sRGB frames), written atomically.
folder = Path(tempfile.mkdtemp(prefix="mitsuba-shade-gallery-"))
gif = animate.write_video(folder / "ripening.gif", [animate.srgb8(f) for f in frames], fps=4)
print(f"wrote {gif.name}: {gif.stat().st_size} bytes, {FRAMES} frames of {SIZE}x{SIZE}")
shutil.rmtree(folder)
