"""View transforms: how a linear render becomes the 8-bit picture of a PNG.

A PNG is for looking, so it goes through a named display rendering transform
of OpenColorIO's built-in studio config (``studio-config-latest``), from the
scene-linear Rec.709 primaries Mitsuba's RGB variants render in
(``Linear Rec.709 (sRGB)``) to the display ``sRGB - Display``:

* ``aces``: the view ``ACES 2.0 - SDR 100 nits (Rec.709)``, a tone curve that
  rolls highlights off (linear 1.0 shows at about 0.71 of display white, 10 at
  about 0.96) instead of clipping them to a flat white disc;
* ``standard``: the view ``Un-tone-mapped``, the plain sRGB encoding, clipped
  at 1 (what PNGs were before view transforms).

``exposure`` (stops) scales the linear image by ``2**exposure`` first. EXRs,
regression references and anything read back as data never go through here:
they stay linear.

Each PNG records its transform in a PNG text chunk (``view_transform``,
through ``mi.Bitmap`` metadata), e.g. ``OpenColorIO 2.6.0 studio-config-latest:
Linear Rec.709 (sRGB) -> sRGB - Display / ACES 2.0 - SDR 100 nits (Rec.709),
exposure +0 stops``; :func:`png_transform` reads it back.

OpenColorIO is optional (the ``tone`` extra: ``pip install
'mitsuba-shade[tone]'``). Without it, asking for a view is refused with one
line naming the extra (:func:`require`); a PNG written with no view asked for
(``view=None``, as ``regress`` and the test harness do for their
comparison pictures) uses Mitsuba's own sRGB encoding and records
``sRGB (Mitsuba, no view transform)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mitsuba as mi
import numpy as np

from mitsuba_shade.errors import ToneError  # noqa: F401 (raised here; importable from here)

#: The short view names of the command line -> OpenColorIO view names of the studio config.
VIEWS = {"aces": "ACES 2.0 - SDR 100 nits (Rec.709)", "standard": "Un-tone-mapped"}
DEFAULT_VIEW = "aces"
CONFIG = "studio-config-latest"
DISPLAY = "sRGB - Display"
#: The colour space Mitsuba's *_rgb variants render in: linear, Rec.709 primaries, D65.
SCENE_LINEAR = "Linear Rec.709 (sRGB)"
#: The PNG text chunk that records the transform.
METADATA_KEY = "view_transform"
#: What a PNG written without a view records.
PLAIN_SRGB = "sRGB (Mitsuba, no view transform)"
#: Exposure bound (stops): 2**64 overflows nothing in float32 and no useful picture needs more.
MAX_EXPOSURE = 64.0


def require() -> None:
    """Raise :class:`ToneError` (one line, naming the extra) when OpenColorIO is not installed."""
    try:
        import PyOpenColorIO  # noqa: F401  (optional: the `tone` extra)
    except ImportError:
        raise ToneError("view transforms (also the 'standard' view) need OpenColorIO: "
                        "pip install 'mitsuba-shade[tone]'") from None


_PROCESSORS: dict = {}


def _processor(view: str):
    """The cached CPU processor of ``SCENE_LINEAR -> DISPLAY / VIEWS[view]``."""
    if view not in _PROCESSORS:
        require()
        import PyOpenColorIO as ocio  # optional: the `tone` extra

        config = ocio.Config.CreateFromBuiltinConfig(CONFIG)
        processor = config.getProcessor(SCENE_LINEAR, DISPLAY, VIEWS[view], ocio.TRANSFORM_DIR_FORWARD)
        _PROCESSORS[view] = processor.getDefaultCPUProcessor()
    return _PROCESSORS[view]


@dataclass(frozen=True)
class ViewTransform:
    """A named view transform of the studio config, with an exposure in stops.

    Parameters
    ----------
    view : str, a key of :data:`VIEWS` (``aces`` or ``standard``)
    exposure : float, stops; the linear image is multiplied by ``2**exposure`` first
    """

    view: str = DEFAULT_VIEW
    exposure: float = 0.0

    def __post_init__(self):
        if self.view not in VIEWS:
            raise ToneError(f"view '{self.view}' is not one of {', '.join(VIEWS)}")
        if not np.isfinite(self.exposure) or abs(self.exposure) > MAX_EXPOSURE:
            raise ToneError(f"exposure {self.exposure} must be a finite number of stops in "
                            f"[-{MAX_EXPOSURE:g}, {MAX_EXPOSURE:g}]")

    def describe(self) -> str:
        """The text a PNG records: library, config, source, display, view and exposure."""
        import PyOpenColorIO as ocio  # optional: the `tone` extra

        return (f"OpenColorIO {ocio.__version__} {CONFIG}: {SCENE_LINEAR} -> {DISPLAY} / {VIEWS[self.view]}, "
                f"exposure {self.exposure:+g} stops")

    def apply(self, image) -> np.ndarray:
        """Linear ``(h, w, c) float`` -> display-encoded ``(h, w, c) float32`` in [0, 1].

        RGB (c >= 3: the first three channels) goes through OpenColorIO; a
        single channel is treated as grey. Negative inputs are clipped to 0
        first (a display has no negative light); the result is clipped to [0, 1].
        """
        array = np.asarray(image, dtype=np.float32)
        grey = array.ndim == 2 or array.shape[-1] < 3
        rgb = np.repeat(array.reshape(array.shape[0], array.shape[1], -1)[..., :1], 3, axis=-1) if grey \
            else array[..., :3]
        rgb = np.ascontiguousarray(np.clip(rgb, 0, None) * np.float32(2.0 ** self.exposure), dtype=np.float32)
        _processor(self.view).applyRGB(rgb)
        rgb = np.clip(np.nan_to_num(rgb, nan=0.0), 0, 1)
        return rgb[..., :1] if grey else rgb


def png_bitmap(image, view: ViewTransform | None):
    """An 8-bit ``mi.Bitmap`` of the linear ``image`` for a PNG, its transform recorded in its metadata."""
    array = np.asarray(image, dtype=np.float32)
    channels = mi.Bitmap.PixelFormat.RGB if array.shape[-1] >= 3 else mi.Bitmap.PixelFormat.Y
    if view is None:
        bitmap = mi.Bitmap(array).convert(channels, mi.Struct.Type.UInt8, srgb_gamma=True)
        text = PLAIN_SRGB
    else:
        encoded = np.round(view.apply(array) * 255).astype(np.uint8)
        bitmap = mi.Bitmap(encoded, channels)
        text = view.describe()
    bitmap.metadata()[METADATA_KEY] = text
    return bitmap


def png_transform(path) -> str | None:
    """The view transform a PNG written here records (its ``view_transform`` text chunk), or ``None``."""
    metadata = mi.Bitmap(str(path)).metadata()
    if METADATA_KEY not in metadata:
        return None
    return str(metadata[METADATA_KEY]).strip('"')
