"""BRDF lobe plots: a plugin against its reference, in the plane of incidence.

For each incident polar angle the plot shows ``f . cos(theta_o)`` (Mitsuba's
``eval``) along the plane of incidence, ``theta_o`` from -90 degrees (the side
of ``wi``) to +90 degrees (the mirror side), as a polar curve, one curve per
BSDF. It is the picture a shading course draws for a lobe, computed from the
plugins themselves.
"""

from __future__ import annotations

import numpy as np

from mitsuba_shade.io import InputError


def parse_bsdf_spec(text: str) -> dict:
    """``"type:name=value,name=value"`` -> a ``mi.load_dict`` dictionary.

    Values that parse as numbers become floats (``int`` for integer-valued
    names such as ``bands``), ``true``/``false`` become booleans, anything else
    stays a string. Example: ``"phong:exponent=30,lobe=mirror"``.
    """
    kind, _, rest = text.partition(":")
    if not kind or not kind.replace("_", "").isalnum():
        raise InputError(f"BSDF spec '{text}' must look like type:name=value,... (e.g. phong:exponent=30)")
    spec = {"type": kind}
    for item in filter(None, rest.split(",")):
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"BSDF spec '{text}': '{item}' is not name=value")
        spec[name] = _parse_value(value)
    return spec


def _parse_value(value: str):
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    try:
        number = float(value)
    except ValueError:
        return value
    return int(number) if value.lstrip("-").isdigit() else number


def lobe_curves(bsdfs: dict, theta_i_deg, samples: int = 721):
    """In-plane ``f cos`` of each BSDF.

    Parameters
    ----------
    bsdfs : {label: loaded BSDF}
    theta_i_deg : sequence of incident polar angles in degrees, each in [0, 90)
    samples : int, number of outgoing angles in [-90, 90] degrees

    Returns
    -------
    theta_o_deg : (samples,) float64
    curves : {label: (len(theta_i_deg), samples) float64}, channel-averaged
    """
    from mitsuba_shade.compare import bsdf_checks as bc

    theta_o = np.linspace(-90.0, 90.0, samples)
    # Positive theta_o lies on the mirror side (azimuth pi from wi at azimuth 0).
    wo = bc.spherical_to_vector(np.radians(np.abs(theta_o)), np.where(theta_o >= 0, np.pi, 0.0)).astype(np.float32)
    curves = {}
    for label, bsdf in bsdfs.items():
        rows = []
        for theta_i in theta_i_deg:
            if not 0 <= theta_i < 90:
                raise InputError(f"incident angle {theta_i} must be in [0, 90) degrees")
            wi = np.broadcast_to(bc.spherical_to_vector(np.radians(theta_i)), wo.shape).astype(np.float32)
            rows.append(bc.evaluate(bsdf, wi, wo)["eval"].mean(axis=1))
        curves[label] = np.array(rows)
    return theta_o, curves


def plot_lobes(theta_o_deg, curves, theta_i_deg, path, title: str = "") -> None:
    """Write a polar lobe plot (PNG/PDF/SVG by extension) with one panel per incident angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(theta_i_deg)
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 2.6 + 0.25 * len(curves)),
                             subplot_kw={"projection": "polar"}, squeeze=False)
    styles = ["-", "--", ":", "-."]
    for k, (ax, theta_i) in enumerate(zip(axes[0], theta_i_deg)):
        peak = max(float(values[k].max()) for values in curves.values()) or 1.0
        for j, (label, values) in enumerate(curves.items()):
            ax.plot(np.radians(theta_o_deg), values[k], styles[j % len(styles)], lw=1.6,
                    label=label if k == 0 else None)
        ax.plot([np.radians(-theta_i)] * 2, [0, 1.05 * peak], color="0.5", lw=0.8)  # incident direction
        ax.set_rlim(0, 1.05 * peak)
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.set_thetamin(-90)
        ax.set_thetamax(90)
        ax.set_title(f"θi = {theta_i:g}°  (grey: ωi)", fontsize=9, pad=2)
        ax.tick_params(labelsize=6)
    fig.legend(loc="lower center", ncol=1, fontsize=8, frameon=False)
    fig.suptitle(title or "f·cos θo in the plane of incidence", fontsize=10)
    fig.subplots_adjust(left=0.03, right=0.97, top=0.85, bottom=0.08 + 0.07 * len(curves), wspace=0.15)
    fig.savefig(path, dpi=120)
    plt.close(fig)
