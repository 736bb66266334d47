"""Pure Dr.Jit shading math shared by the BSDF plugins and the rasterizer.

Every function here works in Mitsuba's local shading frame (z = normal,
``wi`` and ``wo`` pointing away from the surface) on whatever array types the
active variant uses. Mitsuba types are looked up as ``mi.X`` *at call time*,
never bound at import, so one module serves every variant: do not add
module-level aliases such as ``Float = mi.Float``.

Modules
-------
lambert   cosine-weighted diffuse lobe (the reference ``diffuse`` BSDF)
phong     Blinn-Phong (n.h) and modified Phong (r.wo) lobes, normalised
"""
