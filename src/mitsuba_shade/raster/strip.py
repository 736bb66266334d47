"""Labelled strips of raster panels: each panel with its ``frequency × model`` written above it.

The text is drawn with a small built-in 5x7 bitmap font (no font file and no
imaging library needed: the strips are written by the core ``demo`` and
``raster`` commands), scaled by an integer factor chosen from the panel width
so that a label stays legible when a README shows the strip at ~830 px. Panels
are laid out in a grid of at most :data:`MAX_STRIP_WIDTH` pixels' width
(wide panels, such as the shading comparison's 480x200, go in rows).
Strips hold linear radiance like the panels; the label band is dark grey with
white text.
"""

from __future__ import annotations

import numpy as np

#: 5x7 glyphs, one string of 7 rows of 5 cells per character ('#' lit); g, j, p, q, y have 9 rows
#: (two below the baseline).
_GLYPHS = {
    "a": ".....|.....|.###.|....#|.####|#...#|.####", "b": "#....|#....|####.|#...#|#...#|#...#|####.",
    "c": ".....|.....|.###.|#....|#....|#...#|.###.", "d": "....#|....#|.####|#...#|#...#|#...#|.####",
    "e": ".....|.....|.###.|#...#|#####|#....|.###.", "f": "..##.|.#...|####.|.#...|.#...|.#...|.#...",
    "g": ".....|.....|.####|#...#|#...#|#...#|.####|....#|.###.", "h": "#....|#....|####.|#...#|#...#|#...#|#...#",
    "i": "..#..|.....|.##..|..#..|..#..|..#..|.###.", "j": "...#.|.....|..##.|...#.|...#.|...#.|...#.|#..#.|.##..",
    "k": "#....|#....|#..#.|#.#..|##...|#.#..|#..#.", "l": ".##..|..#..|..#..|..#..|..#..|..#..|.###.",
    "m": ".....|.....|##.#.|#.#.#|#.#.#|#.#.#|#.#.#", "n": ".....|.....|####.|#...#|#...#|#...#|#...#",
    "o": ".....|.....|.###.|#...#|#...#|#...#|.###.", "p": ".....|.....|####.|#...#|#...#|#...#|####.|#....|#....",
    "q": ".....|.....|.####|#...#|#...#|#...#|.####|....#|....#", "r": ".....|.....|#.##.|##..#|#....|#....|#....",
    "s": ".....|.....|.####|#....|.###.|....#|####.", "t": ".#...|.#...|####.|.#...|.#...|.#..#|..##.",
    "u": ".....|.....|#...#|#...#|#...#|#..##|.##.#", "v": ".....|.....|#...#|#...#|#...#|.#.#.|..#..",
    "w": ".....|.....|#...#|#.#.#|#.#.#|#.#.#|.#.#.", "x": ".....|.....|#...#|.#.#.|..#..|.#.#.|#...#",
    "y": ".....|.....|#...#|#...#|#...#|#...#|.####|....#|.###.", "z": ".....|.....|#####|...#.|..#..|.#...|#####",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.", "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####", "3": "#####|...#.|..#..|...#.|....#|#...#|.###.",
    "4": "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.", "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "6": "..##.|.#...|#....|####.|#...#|#...#|.###.", "7": "#####|....#|...#.|..#..|.#...|.#...|.#...",
    "8": ".###.|#...#|#...#|.###.|#...#|#...#|.###.", "9": ".###.|#...#|#...#|.####|....#|...#.|.##..",
    " ": ".....|.....|.....|.....|.....|.....|.....", "×": ".....|.....|#...#|.#.#.|..#..|.#.#.|#...#",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.", ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "-": ".....|.....|.....|#####|.....|.....|.....", ".": ".....|.....|.....|.....|.....|.##..|.##..",
    ",": ".....|.....|.....|.....|.##..|..#..|.#...", ":": ".....|.##..|.##..|.....|.##..|.##..|.....",
    "/": ".....|....#|...#.|..#..|.#...|#....|.....", "=": ".....|.....|#####|.....|#####|.....|.....",
    "_": ".....|.....|.....|.....|.....|.....|#####", "?": ".###.|#...#|....#|...#.|..#..|.....|..#..",
}
GLYPH_W, GLYPH_H = 5, 9  # a cell: 7 rows above the baseline, 2 below
#: A strip is laid out in as many columns as fit in this width (at least one).
MAX_STRIP_WIDTH = 1500
#: Linear values of the label band and its text (white after any view transform that maps 1 near white).
BAND_VALUE, TEXT_VALUE = 0.02, 1.0


def _glyph(char: str) -> np.ndarray:
    rows = _GLYPHS.get(char.lower(), _GLYPHS["?"]).split("|")
    rows += ["....."] * (GLYPH_H - len(rows))
    return np.array([[c == "#" for c in row] for row in rows], dtype=bool)


def text_mask(text: str, scale: int) -> np.ndarray:
    """The boolean mask (9 scale, 6 scale len(text)) of ``text`` in the built-in font (lower case; unknown: '?')."""
    if not text:
        return np.zeros((GLYPH_H * scale, 0), dtype=bool)
    cells = [np.pad(_glyph(c), ((0, 0), (0, 1))) for c in text]  # one blank column between characters
    mask = np.concatenate(cells, axis=1)[:, :-1]
    return np.kron(mask, np.ones((scale, scale), dtype=bool))


def label_scale(panel_width: int) -> int:
    """The font's integer scale for a panel ``panel_width`` pixels wide: about 22 characters across it."""
    return max(1, min(6, panel_width // (22 * (GLYPH_W + 1))))


def label_lines(label: str, panel_width: int, scale: int) -> list:
    """``label`` broken at its newlines, then at spaces, into lines that fit ``panel_width`` (a word wider
    than that is cut)."""
    per_line = max(1, (panel_width - 2 * scale) // ((GLYPH_W + 1) * scale))
    lines = []
    for part in label.split("\n"):
        lines += _wrap(part, per_line)
    return lines


def _wrap(text: str, per_line: int) -> list:
    lines, line = [], ""
    for word in text.split():
        candidate = f"{line} {word}" if line else word
        if len(candidate) <= per_line:
            line = candidate
        else:
            if line:
                lines.append(line)
            line = word[:per_line]
    return lines + ([line] if line else [])


def labelled_strip(panels, labels, columns: int | None = None) -> np.ndarray:
    """Panels (each (h, w, 3) linear, all the same shape) laid out in a grid, each under a band with its label.

    ``columns`` default: as many as fit in :data:`MAX_STRIP_WIDTH` (at most
    ``len(panels)``). Empty grid cells are the band's grey. Returns (H, W, 3) float32.
    """
    panels = [np.asarray(p, dtype=np.float32) for p in panels]
    if not panels or len(labels) != len(panels):
        raise ValueError("labelled_strip needs one label per panel and at least one panel")
    height, width = panels[0].shape[:2]
    if any(p.shape != panels[0].shape for p in panels):
        raise ValueError("labelled_strip needs panels of one shape")
    if columns is None:
        columns = max(1, min(len(panels), MAX_STRIP_WIDTH // max(width, 1)))
    scale = label_scale(width)
    wrapped = [label_lines(label, width, scale) for label in labels]
    line_height = (GLYPH_H + 1) * scale
    band = max(len(lines) for lines in wrapped) * line_height + 2 * scale
    rows = -(-len(panels) // columns)
    cell_h = band + height
    strip = np.full((rows * cell_h, columns * width, 3), BAND_VALUE, dtype=np.float32)
    for k, (panel, lines) in enumerate(zip(panels, wrapped)):
        top, left = (k // columns) * cell_h, (k % columns) * width
        strip[top + band: top + cell_h, left: left + width] = panel
        for j, line in enumerate(lines):
            mask = text_mask(line, scale)
            y = top + 2 * scale + j * line_height
            x = left + max(0, (width - mask.shape[1]) // 2)
            mask = mask[:, : width - (x - left)]
            view = strip[y: y + mask.shape[0], x: x + mask.shape[1]]
            view[mask] = TEXT_VALUE
    return strip


def panel_label(shading: str, model: str, fitted: bool = False) -> str:
    """A panel's label: ``frequency × model``, with ``(fitted phong)`` where the model used fitted coefficients."""
    return f"{shading} × {model}" + ("\n(fitted phong)" if fitted else "")
