"""Bug: a Lommel-Seeliger (lunar) BSDF that masks with cos >= 0: 0/0 = NaN at exact grazing."""
import drjit as dr
import mitsuba as mi


class UserGrazingNaN(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.albedo = props.get("albedo", 0.8)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _f_cos(self, cos_i, cos_o):
        # f = albedo / (4 pi (cos_i + cos_o)); eval includes cos_o
        return self.albedo * cos_o / (4 * dr.pi * (cos_i + cos_o))

    def _lit(self, si, wo, active):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        return active & (cos_i >= 0) & (cos_o >= 0) & (cos_i <= 1) & (cos_o <= 1)  # the bug: >= 0, not > 0

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        ok = self._lit(si, bs.wo, active) & (bs.pdf > 0)
        value = self._f_cos(mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(bs.wo))
        return bs, dr.select(ok, mi.Spectrum(value / bs.pdf), 0.0)

    def eval(self, ctx, si, wo, active=True):
        value = self._f_cos(mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo))
        return dr.select(self._lit(si, wo, active), mi.Spectrum(value), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        return dr.select(self._lit(si, wo, active), dr.inv_pi * mi.Frame3f.cos_theta(wo), 0.0)

    def to_string(self):
        return "UserGrazingNaN[]"


mi.register_bsdf("user_grazing_nan", lambda props: UserGrazingNaN(props))
