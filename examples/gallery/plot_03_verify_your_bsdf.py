"""
Verify your own BSDF
====================

A BSDF written against Mitsuba's plain Python API, checked by
:func:`mitsuba_shade.testing.check_bsdf`: the chi-square test of ``sample``
against ``pdf``, ``weight == eval / pdf`` on the sampled directions,
``eval_pdf == (eval, pdf)``, the white furnace (albedo <= 1), reciprocity and
a sweep of hard inputs (grazing, below the horizon, NaN and Inf). The same
class is checked twice: correct, and with a classic bug (the sample weight
forgets that cosine-weighted sampling already cancels the cosine). The
checks name the bug; ``mitsuba-shade verify --load my_bsdf.py my_lambert``
does the same from the shell.
"""

import mitsuba_shade  # noqa: F401  (first: it picks the LLVM library before Dr.Jit starts)
import drjit as dr
import matplotlib.pyplot as plt
import mitsuba as mi

from mitsuba_shade.testing import SMALL, check_bsdf

mi.set_variant("llvm_ad_rgb")


class MyLambert(mi.BSDF):
    """A Lambertian BSDF; ``buggy=true`` multiplies the sample weight by cos(theta_o) once too often."""

    reciprocal = True  # a claim: the reciprocity check judges it

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.reflectance = props.get("reflectance", 0.5)
        self.buggy = props.get("buggy", False)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _lit(self, si, wo, active):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1)

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        weight = self.reflectance * (mi.Frame3f.cos_theta(bs.wo) if self.buggy else 1.0)
        ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (bs.pdf > 0)
        return bs, dr.select(ok, mi.Spectrum(weight), 0.0)

    def eval(self, ctx, si, wo, active=True):
        value = self.reflectance * dr.inv_pi * mi.Frame3f.cos_theta(wo)
        return dr.select(self._lit(si, wo, active), mi.Spectrum(value), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        return dr.select(self._lit(si, wo, active), dr.inv_pi * mi.Frame3f.cos_theta(wo), 0.0)

    def to_string(self):
        return f"MyLambert[buggy={self.buggy}]"


mi.register_bsdf("my_lambert", lambda props: MyLambert(props))

# %%
# ``sizes=SMALL``: the sample counts of unit tests (a second or two per
# check); the default sizes are ``verify``'s.
reports = {label: check_bsdf({"type": "my_lambert", "buggy": buggy}, sizes=SMALL)
           for label, buggy in (("correct", False), ("buggy weight", True))}
for label, report in reports.items():
    print(f"--- {label}: {'passed' if report.passed else 'FAILED: ' + ', '.join(sorted(report.failed_checks()))}")
    print(report.format_table())

# %%
# The verdicts side by side: only the ``weight`` check fails for the bug,
# which is the one it is about.
checks = [r.check for r in reports["correct"].results]
colours = {"pass": "tab:green", "FAIL": "tab:red", "info": "tab:gray"}
fig, ax = plt.subplots(figsize=(7, 2.6))
for row, (label, report) in enumerate(reports.items()):
    for col, result in enumerate(report.results):
        ax.add_patch(plt.Rectangle((col, row), 0.95, 0.9, color=colours.get(result.status, "tab:gray")))
        ax.text(col + 0.47, row + 0.45, result.status, ha="center", va="center", color="white", fontsize=9)
ax.set_xlim(0, len(checks))
ax.set_ylim(0, len(reports))
ax.set_xticks([c + 0.47 for c in range(len(checks))], checks, fontsize=9)
ax.set_yticks([r + 0.45 for r in range(len(reports))], list(reports), fontsize=9)
ax.set_title("check_bsdf on MyLambert (green: pass, red: FAIL, grey: info)", fontsize=10)
for side in ("top", "right", "left", "bottom"):
    ax.spines[side].set_visible(False)
fig.tight_layout()
