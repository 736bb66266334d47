"""
Fit a model to a measured BRDF
==============================

A measured BRDF in the MERL format (90 x 90 x 180 samples per colour
channel over Rusinkiewicz's half/difference angles) is rendered by the
``merl`` plugin, and :func:`mitsuba_shade.fit.fit` finds the parameters of
an analytic model that reproduce it (Levenberg-Marquardt on the metric of
Ngan et al. 2005, over a grid of direction pairs).

The MERL database's files are not shipped, so the "measurement" here is a
table tabulated from a BSDF the model cannot represent exactly: Mitsuba's
``roughplastic`` (a dielectric coating over a diffuse base, with its internal
re-reflections). Two models are fitted: our ``phong`` (diffuse + normalised
Blinn-Phong lobe), which has no Fresnel term and fails (the fit says so:
``success`` is false), and ``cooktorrance`` with a dielectric layer over a
diffuse base, which reproduces it. With a file of the database the call is the same:
``fit("gold-metallic-paint.binary", model="phong")``, or
``mitsuba-shade fit gold-metallic-paint.binary --model phong``.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import mitsuba as mi
import numpy as np

from mitsuba_shade import fit, merl
from mitsuba_shade.compare import lobes

mi.set_variant("llvm_ad_rgb")

# %%
# The table (35 MB, 1.5 million entries per channel), written into a scratch folder.
folder = Path(tempfile.mkdtemp(prefix="mitsuba-shade-gallery-"))
measured = {"type": "roughplastic", "alpha": 0.15, "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.1, 0.08]}}
table = merl.tabulate(mi.load_dict(measured), folder / "red_plastic.binary")
print(merl.info(merl.read(table)))

# %%
# The fits: each model's fittable parameters (its declaration says which),
# from a generic start; the coating's multiplier ``specular_reflectance`` is
# held at 1, as a physical dielectric coating has it.
results = {"phong": fit.fit(str(table), model="phong"),
           "cooktorrance:fresnel=dielectric": fit.fit(str(table), model="cooktorrance:fresnel=dielectric",
                                                      fix="specular_reflectance")}
for result in results.values():
    print(result.summary())
print(results["cooktorrance:fresnel=dielectric"].xml)

# %%
# The measured lobe and the fitted ones in the plane of incidence (f cos
# theta_o, mean of the channels, for three incident angles).
bsdfs = {"measured (MERL table)": mi.load_dict({"type": "merl", "filename": str(table)})}
bsdfs.update({f"{model} (rel. error {r.relative_error:.3f})": mi.load_dict(r.spec) for model, r in results.items()})
data = lobes.compute_views(bsdfs, views=("polar",), theta_i_deg=(0, 30, 60))
curves = data["polar"]
fig, axes = plt.subplots(1, 3, figsize=(10.5, 3.4))
for j, (ax, theta_i) in enumerate(zip(axes, (0, 30, 60))):
    for k, (label, values) in enumerate(curves["curves"].items()):
        values = np.asarray(values)[j]
        ax.plot(curves["theta_o_deg"], values if values.ndim == 1 else values.mean(axis=-1), label=label,
                ls=("-", "--", ":")[k], lw=(2.2, 1.2, 1.6)[k])
    ax.set_title(f"theta_i = {theta_i} deg", fontsize=10)
    ax.set_xlabel("theta_o (deg; < 0 on the side of wi)")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("f cos theta_o")
axes[0].legend(fontsize=7, loc="upper left")
fig.suptitle("fitted to a MERL table of roughplastic (alpha 0.15): phong fails, cooktorrance with a dielectric fits")
fig.tight_layout()
shutil.rmtree(folder)
