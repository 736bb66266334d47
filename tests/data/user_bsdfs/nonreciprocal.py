"""Bug: f = rho (1 + cos^2 theta_o) / pi depends on theta_o only, so f(wi, wo) != f(wo, wi),
yet the class claims reciprocity. Everything else (sampling, weight, energy) is right."""
import drjit as dr
import mitsuba as mi


class UserNonReciprocal(mi.BSDF):
    reciprocal = True  # the bug: a false claim

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.reflectance = props.get("reflectance", 0.5)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_i = mi.Frame3f.cos_theta(si.wi)
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        ok = active & (cos_i > 0) & (bs.pdf > 0)
        cos_o = mi.Frame3f.cos_theta(bs.wo)
        return bs, dr.select(ok, mi.Spectrum(self.reflectance * (1 + cos_o * cos_o)), 0.0)

    def eval(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        value = self.reflectance * (1 + cos_o * cos_o) * dr.inv_pi * cos_o
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), mi.Spectrum(value), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), dr.inv_pi * cos_o, 0.0)

    def to_string(self):
        return "UserNonReciprocal[]"


mi.register_bsdf("user_nonreciprocal", lambda props: UserNonReciprocal(props))
