"""The pytest plugin ``mitsuba_shade`` (entry point ``pytest11``): fixtures for a project's own suite.

* ``mitsuba_variant``: parametrises a test over the variants this machine can
  run (:data:`CANDIDATE_VARIANTS` that Mitsuba has and whose backend starts;
  ``--mitsuba-variants=a,b`` picks others); the variant is active in the test
  and the one before is restored after it.
* ``render_regression``: ``render_regression.check(scene)`` renders the scene
  (:func:`mitsuba_shade.testing.render_batches`) and compares it with its
  reference by ``regress``'s statistical test, in pytest-regressions'
  conventions: the reference lives beside the test module in a data folder of
  the module's name (``test_x.py`` -> ``test_x/NAME.exr``, NAME the test's
  name with non-word characters as ``_``); ``--force-regen`` (pytest-regressions'
  flag) or ``--mitsuba-shade-update`` writes it and fails the test saying so;
  a missing reference fails with the command that creates it; a mismatch
  writes the obtained image, the reference, the difference and the p-value
  map (EXR + PNG) into the test's ``tmp_path`` and names them.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import drjit as dr
import mitsuba as mi
import pytest

# This module is mitsuba_shade.pytest_plugin: its package (which picks libLLVM before Dr.Jit loads) and so
# Mitsuba are imported before it, whenever pytest loads the plugin.
import mitsuba_shade

#: Variants tried by ``mitsuba_variant``, where Mitsuba has them and their backend starts.
CANDIDATE_VARIANTS = ("scalar_rgb", "llvm_ad_rgb", "llvm_ad_spectral", "cuda_ad_rgb")
#: The reference render's seed offset: the test and its reference are independent renders.
REFERENCE_SEED = 1_000_003


def pytest_addoption(parser):
    group = parser.getgroup("mitsuba_shade", "mitsuba-shade render regressions")
    group.addoption("--mitsuba-shade-update", action="store_true", default=False,
                    help="write the references of render_regression (then the tests fail once, saying so)")
    if importlib.util.find_spec("pytest_regressions") is None:  # else it defines --force-regen itself
        group.addoption("--force-regen", action="store_true", default=False,
                        help="as --mitsuba-shade-update (pytest-regressions' name)")
    group.addoption("--mitsuba-variants", default=None, metavar="A,B",
                    help="variants of the mitsuba_variant fixture (default: those of "
                         f"{', '.join(CANDIDATE_VARIANTS)} this machine runs)")


def runnable_variants(names=CANDIDATE_VARIANTS) -> list:
    """The variants of ``names`` this Mitsuba has and can start (no CUDA device: no ``cuda_*``)."""

    found = []
    for name in names:
        if name not in mi.variants():
            continue
        if name.startswith("cuda_") and not dr.has_backend(dr.JitBackend.CUDA):
            continue
        if name.startswith("llvm_") and not dr.has_backend(dr.JitBackend.LLVM):
            continue
        found.append(name)
    return found


def chosen_variants(option: str | None) -> list:
    """The variants of ``--mitsuba-variants`` (``None``: :func:`runnable_variants`).

    Raises :class:`pytest.UsageError` (one message, before any test) for a list that names no
    variant (every test would be skipped in silence), a name Mitsuba lacks, or one whose backend
    does not start here (every test would error with an ``ImportError`` traceback of its own).
    """
    if option is None:
        return runnable_variants()
    names = list(dict.fromkeys(v.strip() for v in option.split(",") if v.strip()))
    if not names:
        raise pytest.UsageError(f"--mitsuba-variants={option!r} names no variant; give e.g. "
                                "--mitsuba-variants=scalar_rgb,llvm_ad_rgb, or leave it out for every runnable one")
    # only when the option is given: a suite that never names variants loads no Mitsuba at configure time
    import mitsuba_shade  # noqa: F401  (picks libLLVM before Dr.Jit loads)
    import mitsuba as mi

    runnable = runnable_variants(tuple(mi.variants()))
    bad = [n for n in names if n not in runnable]
    if bad:
        why = "is not a variant of this Mitsuba" if bad[0] not in mi.variants() else "cannot start on this machine"
        raise pytest.UsageError(f"--mitsuba-variants: '{bad[0]}' {why}; runnable here: {', '.join(runnable)}")
    return names


def pytest_configure(config):
    if config.getoption("mitsuba_variants", default=None) is not None:  # a bad list: one error, before collection
        config._mitsuba_shade_variants = chosen_variants(config.getoption("mitsuba_variants"))


def pytest_generate_tests(metafunc):
    if "mitsuba_variant" in metafunc.fixturenames:
        names = getattr(metafunc.config, "_mitsuba_shade_variants", None) or runnable_variants()
        metafunc.parametrize("mitsuba_variant", names, indirect=True)


@pytest.fixture
def mitsuba_variant(request):
    """The name of the Mitsuba variant this test runs in (active; restored after the test)."""
    name = getattr(request, "param", None) or "llvm_ad_rgb"
    before = mi.variant()
    mitsuba_shade.set_variant(name)
    yield name
    if before is not None:
        mi.set_variant(before)


def _update(config) -> bool:
    return bool(config.getoption("mitsuba_shade_update") or config.getoption("force_regen", default=False))


class RenderRegression:
    """What the ``render_regression`` fixture returns; see :meth:`check`."""

    def __init__(self, request, tmp_path: Path):
        self.request, self.tmp_path = request, tmp_path
        module = Path(request.node.fspath)
        self.datadir = module.parent / module.stem
        self.update = _update(request.config)

    def reference_path(self, basename: str | None = None) -> Path:
        return self.datadir / f"{basename or re.sub(r'[^A-Za-z0-9_]', '_', self.request.node.name)}.exr"

    def check(self, scene, basename: str | None = None, spp: int = 16, batches: int = 8, seed: int = 0) -> None:
        """Render ``scene`` (a loaded scene, file or dict) and compare it with its stored reference."""
        # start-up: testing imports compare.verify (2-5 s here: trimesh, scipy); pytest loads this plugin always
        from mitsuba_shade import testing

        path = self.reference_path(basename)
        name = path.stem
        if self.update:
            testing.write_batches(path, testing.render_batches(scene, spp, batches, seed + REFERENCE_SEED))
            pytest.fail(f"render_regression: wrote the reference {path}; the next run compares with it",
                        pytrace=False)
        if not path.is_file():
            pytest.fail(f"render_regression: no reference {path}; create it with: "
                        f"pytest '{self.request.node.nodeid}' --force-regen (or --mitsuba-shade-update)",
                        pytrace=False)
        image = testing.render_batches(scene, spp, batches, seed)
        try:
            testing.assert_render_matches(image, path, batches, batches, out=self.tmp_path, name=name)
        except testing.RenderMismatchError as exc:
            pytest.fail(f"render_regression: {exc}\n  (reference: {path}; if the change is intended, "
                        f"re-run with --force-regen)", pytrace=False)
        except ValueError as exc:
            pytest.fail(f"render_regression: {exc}; re-create the reference with --force-regen", pytrace=False)


@pytest.fixture
def render_regression(request, tmp_path):
    """``render_regression.check(scene, basename=None, spp=16, batches=8, seed=0)``: see the module docstring."""
    return RenderRegression(request, tmp_path)
