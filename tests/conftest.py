"""Shared test set-up.

``mitsuba_shade`` is imported first: it chooses the LLVM library, which must
happen before ``drjit`` is imported anywhere.

Every test runs in a Mitsuba variant set by the one autouse fixture
:func:`variant` below, never at module import (modules would then switch the
variant under each other's feet, depending on collection order):

* by default ``llvm_ad_rgb``;
* ``@pytest.mark.variant("scalar_rgb")`` runs a test (or, as ``pytestmark``, a
  module) in another variant;
* ``@pytest.mark.parametrize("variant", [...], indirect=True)`` runs it in
  several; the test receives the variant's name as its ``variant`` argument.

The fixture sets the variant before the test and again after it, so a test
that switches variants itself cannot leak its choice into the next one.
"""

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit: it picks libLLVM)
import mitsuba as mi
import pytest

#: The variant of every test that does not ask for another.
DEFAULT_VARIANT = "llvm_ad_rgb"


def pytest_configure(config):
    config.addinivalue_line("markers", "variant(name): run the test in Mitsuba variant NAME "
                                       f"(default {DEFAULT_VARIANT})")


@pytest.fixture(autouse=True)
def variant(request):
    """The name of the Mitsuba variant this test runs in (already active)."""
    name = getattr(request, "param", None)
    if name is None:
        marker = request.node.get_closest_marker("variant")
        name = marker.args[0] if marker else DEFAULT_VARIANT
    mi.set_variant(name)
    yield name
    mi.set_variant(DEFAULT_VARIANT)
