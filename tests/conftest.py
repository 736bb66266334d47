"""Shared test set-up: the package is imported first (it chooses the LLVM
library), and each test module sets the variant it needs through the
``variant`` fixture below, since modules switch variants."""

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit: it picks libLLVM)
import mitsuba as mi
import pytest


@pytest.fixture
def llvm_rgb():
    """Activate llvm_ad_rgb for one test (and restore nothing: every test sets its own)."""
    mi.set_variant("llvm_ad_rgb")


@pytest.fixture
def scalar_rgb():
    mi.set_variant("scalar_rgb")
