"""Measurement of BSDFs: hemisphere quadrature, directional albedo (one API), lobe data. No plotting.

Modules
-------
quadrature  directions on the hemisphere, the Gauss-Legendre x trapezoid product rule,
            ``fcos`` (a BSDF's ``eval`` on NumPy direction arrays)
albedo      :func:`albedo`, the directional albedo by quadrature, quasi-Monte Carlo or Monte Carlo,
            each method's error stated; :func:`albedo_device` the QMC estimate left on the device
lobes       the numbers behind the ``lobes`` views: in-plane curves, the 3D lobe, the
            Rusinkiewicz slice, the rasterized sphere, the relative L2 metric

The figures drawn from these numbers live in :mod:`mitsuba_shade.compare.lobes`;
nothing here imports matplotlib.
"""

from mitsuba_shade.measure.albedo import METHODS, Albedo, albedo, albedo_device
from mitsuba_shade.measure.quadrature import direction, fcos, hemisphere_quadrature, incident

__all__ = ["METHODS", "Albedo", "albedo", "albedo_device", "direction", "fcos", "hemisphere_quadrature",
           "incident"]
