"""Bug: pdf() (and bs.pdf) claim uniform hemisphere sampling; sample() draws cosine-weighted."""
import drjit as dr
import mitsuba as mi


class UserBadPdf(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.reflectance = props.get("reflectance", 0.5)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_i = mi.Frame3f.cos_theta(si.wi)
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)  # the bug: pdf() says uniform
        bs.pdf = self.pdf(ctx, si, bs.wo, active)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        ok = active & (cos_i > 0) & (bs.pdf > 0)
        return bs, dr.select(ok, self.eval(ctx, si, bs.wo, active) / bs.pdf, 0.0)

    def eval(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), mi.Spectrum(self.reflectance * dr.inv_pi * cos_o), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), dr.inv_two_pi, 0.0)

    def to_string(self):
        return "UserBadPdf[]"


mi.register_bsdf("user_bad_pdf", lambda props: UserBadPdf(props))
