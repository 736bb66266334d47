"""Time of ``verify SPEC`` for one BSDF with every check at the default sizes (goal: <= 15 s on 2 cores).

Measures ``check_bsdf`` on the user-style Lambertian of the tests
(``tests/data/user_bsdfs/lambert.py``) and on Mitsuba's roughconductor in
llvm_ad_rgb, the first (full) variant, in the same run, and prints each
check's share. The first run of each BSDF includes the JIT compilation of its
kernels, which is what a user's ``verify`` call pays; the second shows the
cached cost. Run: ``.venv/bin/python bench/bench_verify.py``.
"""

import time
from pathlib import Path

import mitsuba_shade  # noqa: F401  (picks libLLVM first)
import mitsuba as mi

from mitsuba_shade.compare import verify


def timed_checks(bsdf, label):
    import drjit as dr

    rows = []
    for check in verify.CHECKS[:-1]:
        start = time.perf_counter()
        report = verify.check_bsdf(bsdf, checks=[check], label=label)
        dr.sync_thread()
        rows.append((check, time.perf_counter() - start, report.results[0].status))
    return rows


def main():
    mitsuba_shade.set_variant("llvm_ad_rgb")
    user = Path(__file__).resolve().parents[1] / "tests" / "data" / "user_bsdfs" / "lambert.py"
    verify.run_load_files([user])
    for spec in ({"type": "user_lambert"}, {"type": "roughconductor", "alpha": 0.2}):
        for attempt in ("first", "second"):
            rows = timed_checks(mi.load_dict(spec), spec["type"])
            total = sum(t for _, t, _ in rows)
            parts = ", ".join(f"{c} {t:.1f} s ({s})" for c, t, s in rows)
            print(f"{spec['type']:15s} {attempt:6s} run: {total:5.1f} s  [{parts}]")


if __name__ == "__main__":
    main()
