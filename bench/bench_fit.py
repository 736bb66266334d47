"""Time of a realistic fit, against SciPy's least_squares on the same problem.

Each case is a measured-style target: a MERL table written by
``mitsuba_shade.merl.tabulate`` from a known model (roughconductor Cu,
alpha 0.15; roughplastic alpha 0.2 fitted by phong and by a Schlick
cooktorrance), read back by the ``merl`` plugin, the default Ngan metric
and grid (about 5100 direction pairs). For each it times

* (a) ``mitsuba_shade.fit.fit``: Levenberg-Marquardt, Jacobians by Dr.Jit's
  forward-mode AD through the plugin, and
* (b) the peer: ``scipy.optimize.least_squares`` (trust-region reflective,
  its default) on the very same residual (:func:`mitsuba_shade.fit.prepare`),
  with its finite-difference Jacobian (relative step 1e-3: the residual is
  float32, and SciPy's default step of ~1e-8 sees only its rounding and
  stops at the start),

each the median of ``--runs`` runs after one warm-up (kernel compilation), and
prints both times, their ratio a/b and both final errors (the peer must reach
the same error for the ratio to mean anything).

Usage: ``.venv/bin/python bench/bench_fit.py [--runs N]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

CASES = (
    ("MERL(roughconductor Cu, alpha 0.15) by cooktorrance", {"type": "roughconductor", "alpha": 0.15,
                                                              "material": "Cu"}, "cooktorrance"),
    ("MERL(roughplastic alpha 0.2) by phong", {"type": "roughplastic", "alpha": 0.2}, "phong"),
    ("MERL(roughplastic alpha 0.2) by cooktorrance schlick", {"type": "roughplastic", "alpha": 0.2},
     "cooktorrance:fresnel=schlick"),
)


def peer(path, model):
    """SciPy's least_squares on fit.prepare's residual; returns (seconds, error)."""
    from scipy.optimize import least_squares

    from mitsuba_shade import fit

    t0 = time.perf_counter()
    problem = fit.prepare(str(path), model)
    solution = least_squares(problem.residual, problem.start, bounds=(-fit.LATENT_BOUND, fit.LATENT_BOUND),
                             diff_step=1e-3, x_scale="jac", max_nfev=2000)
    seconds = time.perf_counter() - t0
    return seconds, float(solution.cost * 2) ** 0.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    from mitsuba_shade.argtypes import bounded_int

    parser.add_argument("--runs", type=bounded_int(1, 1000), default=5, help="timed runs of each (default 5)")
    args = parser.parse_args()

    import mitsuba_shade

    mitsuba_shade.set_variant("llvm_ad_rgb")
    import mitsuba as mi

    from mitsuba_shade import fit, merl

    print(f"{'case':56s} {'ours (s)':>9s} {'scipy (s)':>10s} {'ratio':>6s}  {'ours E':>10s} {'scipy E':>10s}  "
          "fitted")
    with tempfile.TemporaryDirectory() as tmp:
        for label, spec, model in CASES:
            path = merl.tabulate(mi.load_dict(spec), Path(tmp) / "target.binary", force=True)
            fit.fit(str(path), model)
            peer(path, model)  # warm-up: kernels compiled, caches filled
            ours, theirs = [], []
            for _ in range(args.runs):  # alternating, so machine noise hits both alike
                result = fit.fit(str(path), model)
                ours.append(result.seconds)
                seconds, peer_error = peer(path, model)
                theirs.append(seconds)
            a, b = statistics.median(ours), statistics.median(theirs)
            values = ", ".join(f"{k}={fit.format_value(v)}" for k, v in result.parameters.items())
            print(f"{label:56s} {a:9.3f} {b:10.3f} {a / b:6.2f}  {result.error:10.4g} {peer_error:10.4g}  {values}")


if __name__ == "__main__":
    main()
