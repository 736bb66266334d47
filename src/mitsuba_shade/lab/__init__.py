"""The shading lab of ``mitsuba-shade lab``: one object rasterized at every frequency x model, in the browser.

:mod:`.state` (one page's state on plain arrays: the object, its controls,
the nine panels, the overlays, the scanline, the Chevreul staircase and the
path-traced panel; every value from the page validated there) and
:mod:`.app` (the Bokeh server app). Only :mod:`.app` imports Bokeh.
"""
