"""A correct Lambertian BSDF written against Mitsuba's plain Python API."""
import drjit as dr
import mitsuba as mi


class UserLambert(mi.BSDF):
    reciprocal = True  # a claim: verify checks it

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
        return bs, dr.select(ok, mi.Spectrum(self.reflectance), 0.0)

    def eval(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        value = self.reflectance * dr.inv_pi * cos_o
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), mi.Spectrum(value), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return dr.select(active & (cos_i > 0) & (cos_o > 0) & (cos_o <= 1), dr.inv_pi * cos_o, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def to_string(self):
        return f"UserLambert[reflectance={self.reflectance}]"


mi.register_bsdf("user_lambert", lambda props: UserLambert(props))
