"""Bug: uniform hemisphere sampling whose weight is f / pdf, the cosine forgotten."""
import drjit as dr
import mitsuba as mi


class UserNoCosine(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.reflectance = props.get("reflectance", 0.5)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_i = mi.Frame3f.cos_theta(si.wi)
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_uniform_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_uniform_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        weight = self.reflectance * dr.inv_pi / bs.pdf  # the bug: f / pdf, not f cos / pdf
        return bs, dr.select(active & (cos_i > 0), mi.Spectrum(weight), 0.0)

    def eval(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), mi.Spectrum(self.reflectance * dr.inv_pi * cos_o), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), dr.inv_two_pi, 0.0)

    def to_string(self):
        return "UserNoCosine[]"


mi.register_bsdf("user_no_cosine", lambda props: UserNoCosine(props))
