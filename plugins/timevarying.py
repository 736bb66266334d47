r"""
.. _texture-timevarying:

Time-varying texture (:monosp:`timevarying`)
--------------------------------------------

.. pluginparameters::

 * - start
   - |spectrum| or |texture|
   - D(x): the value at t' = 0, a number, ``rgb``, ``spectrum`` or any
     texture (Default: 0)
   - |exposed|, |differentiable|

 * - end
   - |spectrum| or |texture|
   - A(x) + D(x): the value at t' = 1 (Default: 1)
   - |exposed|, |differentiable|

 * - curve
   - |string|
   - The temporal characteristic curve phi: ``linear``, ``smoothstep``,
     ``sigmoid`` or ``tabulated`` (Default: ``linear``)

 * - steepness
   - |float|
   - Steepness k of the ``sigmoid`` curve, in (0, 200] (Default: 10)

 * - values
   - |string|
   - ``tabulated`` only: the curve's values at t' = 0, 1/(n-1), ..., 1, at
     least 2, separated by commas or spaces, linearly interpolated; the first
     must be 0 and the last 1.
   - |exposed|, |differentiable|

 * - monotone
   - |bool|
   - ``tabulated`` only: require non-decreasing values (Default: true). With
     false the curve may go back and forth, or overshoot ``end`` (values
     outside [0, 1]) before it settles there.

 * - rate
   - |float| or |texture|
   - R(x) >= 0: how fast the process runs at x (Default: 1)
   - |exposed|, |differentiable|

 * - offset
   - |float| or |texture|
   - O(x): how late the process starts at x (Default: 0)
   - |exposed|, |differentiable|

 * - time
   - |float|
   - A fixed time t in [-1e12, 1e12] that replaces ``si.time``: a still at
     that moment (Default: none, the ray's time, i.e. the sensor's shutter)

The space-time appearance factorization (STAF) of Gu, Tu, Ramamoorthi,
Belhumeur, Matusik and Nayar, *Time-Varying Surface Appearance: Acquisition,
Modeling and Rendering*, ACM TOG 25(3), SIGGRAPH 2006:

.. math::

    p(x, t) = A(x)\,\phi(t') + D(x), \qquad t' = \mathrm{clamp}(R(x)\,t - O(x), 0, 1),

written here as ``start + (end - start) * phi(t')``. Rate and offset maps hold
numbers, not colours: store them as float EXR and load them with ``raw``
true. The curves, on
u = t' in [0, 1], all with phi(0) = 0 and phi(1) = 1:

* ``linear``: phi = u;
* ``smoothstep``: phi = u^2 (3 - 2u);
* ``sigmoid``: the logistic s(u) = 1 / (1 + exp(-k (u - 1/2))) rescaled to
  run from 0 to 1, phi = (s(u) - s(0)) / (s(1) - s(0));
* ``tabulated``: piecewise linear through the given values.

Because t' is clamped, the value stays ``start`` before the process begins
(R t < O) and ``end`` after it is over (R t > O + 1). The range of the
texture over all times and places is known wherever the ranges of ``start``
and ``end`` are (uniform values, bitmaps): ``value_range()`` returns it and
``max()`` its upper end, so a host BSDF checks every value the texture can
take (e.g. a reflectance <= 1) at load, not only today's.

``eval``, ``eval_1``, ``eval_3`` and ``eval_1_grad`` (for ``bumpmap``) follow the nested textures' own methods
(``eval_1`` of an RGB value is its channel mean, as for ``srgb``). ``mean()``
is the mean over the surface at the fixed ``time``, or without one the
average over t in [0, 1] at the mean rate and offset. The texture is
spatially varying (its value depends on the time even where start, end,
rate and offset are uniform). Any variant (scalar or JIT; mono, RGB,
spectral); differentiable in ``start``, ``end``, ``rate``, ``offset`` and
the tabulated ``values``.

.. tabs::
    .. code-tab:: xml

        <bsdf type="roughconductor">
            <texture type="timevarying" name="alpha">
                <float name="start" value="0.02"/>
                <float name="end" value="0.4"/>
                <string name="curve" value="sigmoid"/>
                <float name="steepness" value="8"/>
                <texture type="bitmap" name="offset">
                    <string name="filename" value="textures/patina_offset.exr"/>
                    <boolean name="raw" value="true"/>
                </texture>
            </texture>
        </bsdf>
"""

from __future__ import annotations

import math
import re

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import _params
from mitsuba_shade import declaration as d
from mitsuba_shade.brdf import cell_index, clamp

CURVES = ("linear", "smoothstep", "sigmoid", "tabulated")
#: The sigmoid's steepness: above ~200, exp(k/2) leaves float32 and the curve is a step anyway.
STEEPNESS_MAX = 200.0
#: Largest tabulated curve (a lookup table is a gather: its length does not change the cost, only memory).
VALUES_MAX = 4096
#: A fixed time beyond this is a typing mistake, and would lose every digit of float32 precision.
TIME_MAX = 1e12

DECLARATION = d.Declaration(
    name="timevarying", kind="texture", class_name="TimeVaryingTexture",
    parameters=(
        d.Parameter("start", "spectrum", 0.0, differentiable=True, unbounded=True),
        d.Parameter("end", "spectrum", 1.0, differentiable=True, unbounded=True),
        d.Parameter("curve", "string", "linear", choices=CURVES),
        d.Parameter("steepness", "float", 10.0, d.Range(0.0, STEEPNESS_MAX, low_open=True),
                    only_with=("curve", "sigmoid")),
        d.Parameter("values", "string", None, differentiable=True, only_with=("curve", "tabulated")),
        d.Parameter("monotone", "bool", True, only_with=("curve", "tabulated")),
        d.Parameter("rate", "texture", 1.0, d.NONNEGATIVE, differentiable=True, unbounded=True),
        d.Parameter("offset", "texture", 0.0, differentiable=True, unbounded=True),
        d.Parameter("time", "float", None, d.Range(-TIME_MAX, TIME_MAX)),
    ),
)
PLUGIN = DECLARATION.name
#: Parameters that only one curve reads -> that curve (from the declaration).
ONLY_WITH = {p.name: p.only_with[1] for p in DECLARATION.parameters if p.only_with is not None}


def sigmoid_ends(steepness: float) -> tuple[float, float]:
    """``(s(0), s(1))`` of the logistic s(u) = 1 / (1 + exp(-k (u - 1/2))), in float64."""
    return 1.0 / (1.0 + math.exp(steepness / 2)), 1.0 / (1.0 + math.exp(-steepness / 2))


def parse_values(plugin: str, text) -> list[float]:
    """The ``values`` of a tabulated curve, from a string of numbers separated by commas or spaces.

    Refuses a non-string, an unparsable or non-finite number, fewer than 2
    values, more than :data:`VALUES_MAX`, and a first value other than 0 or a
    last other than 1 (phi(0) = 0, phi(1) = 1: ``start`` and ``end`` are the
    values at the two ends).
    """
    allowed = "allowed: at least 2 finite numbers, from 0 to 1, separated by commas or spaces, e.g. '0, 0.3, 1'"
    if not isinstance(text, str):
        _params.fail(plugin, "values", f"is {text!r}; {allowed}")
    items = [item for item in re.split(r"[,\s]+", text.strip()) if item]
    try:
        numbers = [float(item) for item in items]
    except ValueError:
        _params.fail(plugin, "values", f"is '{text}', not numbers; {allowed}")
    if not all(math.isfinite(v) for v in numbers):
        _params.fail(plugin, "values", f"is '{text}', with a NaN or infinite value; {allowed}")
    if len(numbers) < 2:
        _params.fail(plugin, "values", f"has {len(numbers)} value(s) ('{text}'); {allowed}")
    if len(numbers) > VALUES_MAX:
        _params.fail(plugin, "values", f"has {len(numbers)} values; allowed: at most {VALUES_MAX}")
    if numbers[0] != 0.0 or numbers[-1] != 1.0:
        _params.fail(plugin, "values", f"runs from {numbers[0]:g} to {numbers[-1]:g}; allowed: a curve from "
                     "0 (the value 'start') to 1 (the value 'end')")
    return numbers


def _combine(phi_low: float, phi_high: float, start, end):
    """Bounds of (1 - phi) S + phi E for phi in [phi_low, phi_high], S in ``start``, E in ``end``.

    ``start``/``end`` are ``(low, high)`` with ``None`` where unknown. The
    expression is bilinear, so its extremes lie on the corners of the box;
    with phi in [0, 1] it is a convex combination and each bound needs only
    the matching bounds of S and E.
    """
    if 0.0 <= phi_low and phi_high <= 1.0:
        low = None if None in (start[0], end[0]) else min(start[0], end[0])
        high = None if None in (start[1], end[1]) else max(start[1], end[1])
        return low, high
    if None in (*start, *end):
        return None, None
    corners = [(1 - p) * s + p * e for p in (phi_low, phi_high) for s in start for e in end]
    return min(corners), max(corners)


class TimeVaryingTexture(mi.Texture):
    declaration = DECLARATION
    def __init__(self, props):
        mi.Texture.__init__(self, props)
        self.m_start = _params.get_texture(props, PLUGIN, "start", 0.0, unbounded=True)
        self.m_end = _params.get_texture(props, PLUGIN, "end", 1.0, unbounded=True)
        self.m_rate = _params.get_texture(props, PLUGIN, "rate", 1.0, unbounded=True)
        self.m_offset = _params.get_texture(props, PLUGIN, "offset", 0.0, unbounded=True)
        self.m_curve = _params.read(props, DECLARATION, "curve")
        for name, needed in ONLY_WITH.items():
            if name in props and self.m_curve != needed:
                _params.fail(PLUGIN, name, f"is given for curve '{self.m_curve}'; allowed: only with curve "
                             f"'{needed}'")
        self.m_steepness = _params.read(props, DECLARATION, "steepness")
        s0, s1 = sigmoid_ends(self.m_steepness)
        self.m_sigmoid_low, self.m_sigmoid_scale = s0, 1.0 / (s1 - s0)
        self.m_size, self.m_table, self.m_values = 0, None, None
        if self.m_curve == "tabulated":
            if "values" not in props:
                _params.fail(PLUGIN, "values", "is missing; allowed: the tabulated curve's values, at least 2")
            monotone = _params.read(props, DECLARATION, "monotone")
            table = parse_values(PLUGIN, props.get("values"))
            if monotone and any(b < a for a, b in zip(table, table[1:])):
                _params.fail(PLUGIN, "values", f"'{props.get('values')}' decreases; allowed: a non-decreasing "
                             "curve (or set <boolean name=\"monotone\" value=\"false\"/>)")
            self.m_size, self.m_table = len(table), table
            self.m_values = mi.Float(self.m_table) if dr.is_jit_v(mi.Float) else None
        self.m_time = None
        if "time" in props:
            self.m_time = _params.read(props, DECLARATION, "time")
        self._validate()

    def _validate(self):
        for name, texture in (("start", self.m_start), ("end", self.m_end), ("offset", self.m_offset),
                              ("rate", self.m_rate)):
            known = _params.texture_range(texture)
            if known is not None and not all(math.isfinite(v) for v in known if v is not None):
                shown = "nan" if any(math.isnan(v) for v in known if v is not None) else "infinite"
                _params.fail(PLUGIN, name, f"is {shown}; allowed: finite values (a number, an rgb or a texture)")
        _params.check_range(PLUGIN, "rate", self.m_rate, 0.0, math.inf)
        if self.m_table is not None and not all(math.isfinite(v) for v in self._table()):
            _params.fail(PLUGIN, "values", "has a NaN or infinite value; allowed: finite numbers")

    def _table(self) -> list[float]:
        # One transfer, not one per value: this runs after every parameter update of an optimisation.
        return self.m_table if self.m_values is None else np.array(self.m_values, dtype=np.float64).tolist()

    # --- the curve -----------------------------------------------------------

    def _time(self, si):
        """t: the fixed ``time``, else the interaction's own."""
        return si.time if self.m_time is None else mi.Float(self.m_time)

    def local_time(self, si):
        """t' = clamp(R(x) t - O(x), 0, 1) at the interaction.

        A NaN (a NaN ``si.time``, or R = 0 at an infinite time) gives t' = 0, the value ``start``;
        t = +inf with R > 0 gives 1 (``end``), t = -inf gives 0 (:func:`mitsuba_shade.brdf.clamp`).
        """
        return clamp(self.m_rate.eval_1(si) * self._time(si) - self.m_offset.eval_1(si), 0.0, 1.0)

    def curve(self, u):
        """phi(u) for u in [0, 1]."""
        if self.m_curve == "linear":
            return u
        if self.m_curve == "smoothstep":
            return u * u * (3.0 - 2.0 * u)
        if self.m_curve == "sigmoid":
            s = dr.rcp(1.0 + dr.exp(-self.m_steepness * (u - 0.5)))
            return (s - self.m_sigmoid_low) * self.m_sigmoid_scale
        x = u * (self.m_size - 1)
        i = mi.UInt32(cell_index(x, self.m_size - 1))  # the segment, clamped before it is an integer (NaN: 0)
        w = x - mi.Float(i)
        if self.m_values is None:  # scalar variants: one lookup in a Python list
            i = int(i)
            return dr.fma(self.m_table[i + 1] - self.m_table[i], w, self.m_table[i])
        low = dr.gather(mi.Float, self.m_values, i)
        high = dr.gather(mi.Float, self.m_values, i + 1)
        return dr.fma(high - low, w, low)

    def curve_slope(self, u):
        """dphi/du at u in [0, 1] (the slope of the segment for a table)."""
        if self.m_curve == "linear":
            return dr.full(mi.Float, 1.0, dr.width(u)) if dr.is_jit_v(mi.Float) else 1.0
        if self.m_curve == "smoothstep":
            return 6.0 * u * (1.0 - u)
        if self.m_curve == "sigmoid":
            s = dr.rcp(1.0 + dr.exp(-self.m_steepness * (u - 0.5)))
            return self.m_steepness * s * (1.0 - s) * self.m_sigmoid_scale
        i = mi.UInt32(cell_index(u * (self.m_size - 1), self.m_size - 1))
        if self.m_values is None:
            i = int(i)
            return (self.m_table[i + 1] - self.m_table[i]) * (self.m_size - 1)
        return (dr.gather(mi.Float, self.m_values, i + 1) - dr.gather(mi.Float, self.m_values, i)) * (self.m_size - 1)

    def phi(self, si):
        """phi(t') at the interaction (a Float)."""
        return self.curve(self.local_time(si))

    # --- the texture interface -----------------------------------------------

    def eval(self, si, active=True):
        start = self.m_start.eval(si, active)
        return dr.fma(self.m_end.eval(si, active) - start, self.phi(si), start)

    def eval_3(self, si, active=True):
        start = self.m_start.eval_3(si, active)
        return dr.fma(self.m_end.eval_3(si, active) - start, self.phi(si), start)

    def eval_1(self, si, active=True):
        start = self.m_start.eval_1(si, active)
        return dr.fma(self.m_end.eval_1(si, active) - start, self.phi(si), start)

    def eval_1_grad(self, si, active=True):
        """Gradient of ``eval_1`` with respect to uv (what ``bumpmap`` calls), by the chain rule:

        d(start)/duv (1 - phi) + d(end)/duv phi + (end - start) phi'(t') (t dR/duv - dO/duv),

        the last term only where t' is not clamped. A nested texture that is not spatially varying
        contributes 0 (Mitsuba's ``srgb`` does not implement ``eval_1_grad``).
        """
        def grad(texture):
            if not texture.is_spatially_varying():
                return mi.Vector2f(0.0)
            return texture.eval_1_grad(si, active)

        t = self._time(si)
        raw = self.m_rate.eval_1(si, active) * t - self.m_offset.eval_1(si, active)
        u = clamp(raw, 0.0, 1.0)
        phi = self.curve(u)
        start, end = self.m_start.eval_1(si, active), self.m_end.eval_1(si, active)
        inside = (raw > 0.0) & (raw < 1.0)
        slope = dr.select(inside, self.curve_slope(u), 0.0)
        local = grad(self.m_rate) * t - grad(self.m_offset)
        return grad(self.m_start) * (1.0 - phi) + grad(self.m_end) * phi + local * ((end - start) * slope)

    def mean(self):
        start, end = _params.texture_mean(self.m_start), _params.texture_mean(self.m_end)
        if start is None or end is None:
            raise RuntimeError(f"{PLUGIN}: mean() is not known (a nested 'start' or 'end' texture provides none)")
        rate = _params.texture_mean(self.m_rate)
        offset = _params.texture_mean(self.m_offset)
        rate, offset = (1.0 if rate is None else rate), (0.0 if offset is None else offset)
        times = [self.m_time] if self.m_time is not None else [(k + 0.5) / 256 for k in range(256)]
        local = [min(max(rate * t - offset, 0.0), 1.0) for t in times]
        if dr.is_jit_v(mi.Float):  # one kernel for all the times
            phis = [float(v) for v in np.array(self.curve(mi.Float(local)), dtype=np.float64)]
        else:
            phis = [float(self.curve(u)) for u in local]
        return start + (end - start) * sum(phis) / len(phis)

    def phi_range(self) -> tuple[float, float]:
        """``(min, max)`` of phi over [0, 1]: [0, 1] unless a non-monotone tabulated curve overshoots."""
        if self.m_table is None:
            return 0.0, 1.0
        table = self._table()
        return min(table), max(table)

    def value_range(self):
        """``(min, max)`` of the values over all times and places, ``None`` where unknown.

        ``min`` may be ``None`` (only an upper bound known). From the ranges of
        ``start`` and ``end`` (:func:`mitsuba_shade._params.texture_range`)
        and of the curve.
        """
        unknown = (None, None)
        start = _params.texture_range(self.m_start) or unknown
        end = _params.texture_range(self.m_end) or unknown
        low, high = _combine(*self.phi_range(), start, end)
        return None if high is None else (low, high)

    def max(self):
        known = self.value_range()
        if known is None:
            raise RuntimeError(f"{PLUGIN}: max() is not known (a nested texture's range is unknown)")
        return known[1]

    def is_spatially_varying(self):
        return True

    def traverse(self, callback):
        flags = mi.ParamFlags.Differentiable
        callback.put("start", self.m_start, flags)
        callback.put("end", self.m_end, flags)
        callback.put("rate", self.m_rate, flags)
        callback.put("offset", self.m_offset, flags)
        if self.m_values is not None:
            callback.put("values", self.m_values, flags)

    def parameters_changed(self, keys):
        self._validate()

    def to_string(self):
        curve = self.m_curve + (f", steepness={self.m_steepness:g}" if self.m_curve == "sigmoid" else "")
        time = "si.time" if self.m_time is None else f"{self.m_time:g}"
        return (f"TimeVaryingTexture[curve={curve}, time={time},\n  start={self.m_start},\n  end={self.m_end},\n"
                f"  rate={self.m_rate},\n  offset={self.m_offset}]")
