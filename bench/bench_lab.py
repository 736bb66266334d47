"""Server-side latency of ``mitsuba-shade lab`` (llvm_ad_rgb): a slider move and a light drag.

Times, on a Bokeh page built in-process exactly as the server builds one per
tab (:class:`mitsuba_shade.lab.app.Page` on a ``bokeh.document.Document``,
panels of ``--size`` pixels, default 384^2):

* (a) a kd slider move -> the six classic and toon panels re-shaded (the
  state's :meth:`~mitsuba_shade.lab.state.Lab.set_classic`) and pushed into
  their Bokeh sources with the profile; target <= 50 ms;
* (b) a light drag (a Pan event on a panel) -> all nine panels; target <= 30 ms;
* (c) a BSDF parameter (its exponent) -> the three bsdf panels, for reference;
* each split into the state's part (shading, read back) and the page's
  (sRGB pictures, overlays, the sources set).

Medians over ``--moves`` moves at values never used before, after a warm-up.
The websocket transfer and the browser's drawing are not included;
``tests/test_lab_browser.py`` prints the end-to-end figure measured in Chromium.
The machine's load average is printed beside the numbers: on a shared machine
the wall times are upper bounds; the CPU time of the process (all of Dr.Jit's
threads) is the work a move costs, whatever the load.

Usage: ``.venv/bin/python bench/bench_lab.py [--size 384] [--moves 20] [--subdivision 3]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import mitsuba_shade

TARGET_SLIDER_MS, TARGET_LIGHT_MS = 50.0, 30.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=384, help="panel side in pixels (default 384)")
    parser.add_argument("--moves", type=int, default=20, help="timed moves of each kind (default 20)")
    parser.add_argument("--subdivision", type=int, default=3, help="icosphere subdivision (default 3)")
    args = parser.parse_args()
    mitsuba_shade.set_variant("llvm_ad_rgb")
    import numpy as np
    from bokeh import events
    from bokeh.document import Document

    from mitsuba_shade.lab import app, state

    lab = state.Lab(size=args.size)
    doc = Document()
    page = app.Page(doc, lab)
    doc.select_one({"name": "tessellation"}).value = f"icosphere {args.subdivision}"
    kd = doc.select_one({"name": "classic_kd"})
    exponent = doc.select_one({"name": "bsdf_exponent"})
    fig = page.figures["phong", "classic"]

    def timed(action, values):
        total, in_state, cpu = [], [], []
        original = state.Lab.render

        def render(self, panels=state.PANELS):
            start = time.perf_counter()
            result = original(self, panels)
            in_state.append(time.perf_counter() - start)
            return result

        state.Lab.render = render
        try:
            for value in values:
                start, start_cpu = time.perf_counter(), time.process_time()
                action(value)
                total.append(time.perf_counter() - start)
                cpu.append(time.process_time() - start_cpu)
                if page.message.text:
                    raise SystemExit(f"the page refused a move: {page.message.text}")
        finally:
            state.Lab.render = original
        return 1e3 * statistics.median(total), 1e3 * statistics.median(in_state), 1e3 * statistics.median(cpu)

    rng = np.random.default_rng(7)
    kd_values = rng.uniform(0.1, 0.9, args.moves + 3)
    points = rng.uniform(0.2, 0.8, (args.moves + 3, 2)) * args.size
    exponents = np.log10(rng.uniform(5, 500, args.moves + 3))

    def set_kd(v):
        kd.value = float(v)

    def drag(p):  # a pan event, then the next-tick callback that shades its point (as the server runs it)
        page.on_panel_event(events.Pan(fig, x=float(p[0]), y=float(p[1])))
        for callback in list(doc.session_callbacks):
            doc.remove_next_tick_callback(callback)
            callback.callback()

    def set_exponent(v):
        exponent.value = float(v)

    for action, values in ((set_kd, kd_values[:3]), (drag, points[:3]), (set_exponent, exponents[:3])):
        timed(action, values)  # warm-up: first compilations
    load = os.getloadavg()
    results = {"kd slider -> 6 panels": (timed(set_kd, kd_values[3:]), TARGET_SLIDER_MS),
               "light drag -> 9 panels": (timed(drag, points[3:]), TARGET_LIGHT_MS),
               "BSDF exponent -> 3 panels": (timed(set_exponent, exponents[3:]), None)}
    load_after = os.getloadavg()
    cores = os.cpu_count()
    print(f"mitsuba-shade lab, server side, {args.size}^2 panels, icosphere {args.subdivision} "
          f"({20 * 4 ** args.subdivision} triangles), medians of {args.moves} moves")
    print(f"load average {load[0]:.2f} before, {load_after[0]:.2f} after, on {cores} cores")
    for what, ((total, in_state, cpu), target) in results.items():
        verdict = "" if target is None else f"  target <= {target:.0f} ms: {'met' if total <= target else 'NOT met'}"
        print(f"  {what:28s} {total:7.1f} ms wall (state {in_state:6.1f}, page {total - in_state:5.1f}), "
              f"{cpu:6.1f} ms CPU (all threads){verdict}")


if __name__ == "__main__":
    main()
