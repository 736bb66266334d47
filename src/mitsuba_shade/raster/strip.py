"""Labelled strips of raster panels: each panel with its ``frequency × model`` written above it.

The text is drawn with a small built-in 5x7 bitmap font (no font file and no
imaging library needed: the strips are written by the core ``demo`` and
``raster`` commands), scaled by an integer factor chosen from the panel width
so that a label stays legible when a README shows the strip at ~830 px. Panels
are laid out in a grid of at most :data:`MAX_STRIP_WIDTH` pixels' width
(wide panels, such as the shading comparison's 480x200, go in rows).
Strips hold linear radiance like the panels; the label band is dark grey with
white text. :func:`draw_text` writes a label into a panel itself (the demo
names each object of a scene that compares tessellations by its subdivision).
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


def labelled_strip(panels, labels, columns: int | None = None, scale: int | None = None) -> np.ndarray:
    """Panels (each (h, w, 3) linear, all the same shape) laid out in a grid, each under a band with its label.

    ``columns`` default: as many as fit in :data:`MAX_STRIP_WIDTH` (at most
    ``len(panels)``). ``scale``: the font's integer scale (default :func:`label_scale` of the panel width).
    Empty grid cells are the band's grey. Returns (H, W, 3) float32.
    """
    panels = [np.asarray(p, dtype=np.float32) for p in panels]
    if not panels or len(labels) != len(panels):
        raise ValueError("labelled_strip needs one label per panel and at least one panel")
    height, width = panels[0].shape[:2]
    if any(p.shape != panels[0].shape for p in panels):
        raise ValueError("labelled_strip needs panels of one shape")
    if columns is None:
        columns = max(1, min(len(panels), MAX_STRIP_WIDTH // max(width, 1)))
    scale = label_scale(width) if scale is None else max(1, int(scale))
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


def draw_text(image, text: str, x_centre: float, top: float, scale: int) -> None:
    """Write ``text`` (lines split at newlines) into the linear ``(h, w, 3)`` ``image`` in place, each line
    centred on column ``x_centre``, the first one's top at row ``top``: white text on a box of the band's dark
    grey (legible on any panel). Whatever falls outside the image is cut off."""
    lines = text.split("\n")
    masks = [text_mask(line, scale) for line in lines]
    line_height = (GLYPH_H + 1) * scale
    widest = max(m.shape[1] for m in masks)
    height, width = image.shape[:2]

    def clipped(y0, x0, h, w):
        y0, x0 = int(round(y0)), int(round(x0))
        ys, xs = max(y0, 0), max(x0, 0)
        ye, xe = min(y0 + h, height), min(x0 + w, width)
        return (ys, ye, xs, xe, ys - y0, xs - x0) if ye > ys and xe > xs else None

    box = clipped(top - scale, x_centre - widest / 2 - scale, len(lines) * line_height + scale, widest + 2 * scale)
    if box is not None:
        image[box[0]:box[1], box[2]:box[3]] = BAND_VALUE
    for j, mask in enumerate(masks):
        region = clipped(top + j * line_height, x_centre - mask.shape[1] / 2, *mask.shape)
        if region is None:
            continue
        ys, ye, xs, xe, dy, dx = region
        view = image[ys:ye, xs:xe]
        view[mask[dy:dy + ye - ys, dx:dx + xe - xs]] = TEXT_VALUE


def panel_label(shading: str, model: str, fitted: bool = False) -> str:
    """A panel's label: ``frequency × model``, with ``(fitted phong)`` where the model used fitted coefficients."""
    return f"{shading} × {model}" + ("\n(fitted phong)" if fitted else "")


#: Integer scales of the bitmap font of the object labels: the subdivision (12 px per character: "sub 4"
#: is 58 px, less than the 94 px between the shading comparison's objects) over the triangle count (6 px).
OBJECT_LABEL_SCALE, OBJECT_DETAIL_SCALE = 2, 1


def icosphere_level(vertices: int, faces: int):
    """The subdivision s of a closed icosphere of ``vertices`` and ``faces`` (10 4^s + 2 and 20 4^s), or None."""
    for level in range(9):
        if faces == 20 * 4 ** level and vertices == 10 * 4 ** level + 2:
            return level
    return None


def object_labels(raster_scene) -> list:
    """Labels naming each object of a scene that compares tessellations: ``[(x, top, title, detail)]``.

    The objects are the connected pieces of the scene's meshes (Mitsuba merges shapes with equal BSDFs into
    one mesh). Only a scene with icospheres of two or more subdivisions is labelled (the shading
    comparison); then an icosphere's title is ``sub S`` and any piece's detail its triangle count, centred
    (pixel column ``x``) under the piece's projected outline (row ``top``), in the raster scene's camera.
    Pieces behind the camera's near plane are left out.
    """
    import trimesh  # optional extra; start-up: ~0.5 s that the rasterizer alone does not need

    camera = raster_scene.camera
    pieces = []
    for mesh in raster_scene.meshes:
        if len(mesh.faces) == 0:
            continue
        labels = trimesh.graph.connected_component_labels(trimesh.graph.face_adjacency(mesh.faces),
                                                          node_count=len(mesh.faces))
        for label in np.unique(labels):
            faces = mesh.faces[labels == label]
            used = np.unique(faces)
            level = icosphere_level(len(used), len(faces))
            pieces.append((mesh.positions[used].astype(np.float64), len(faces), level))
    if len({level for _, _, level in pieces if level is not None}) < 2:
        return []
    result = []
    for points, faces, level in pieces:
        local = np.c_[points, np.ones(len(points))] @ np.asarray(camera.world_to_camera).T
        if np.any(local[:, 2] <= camera.near):
            continue
        x = 0.5 * camera.width - camera.focal_pixels * local[:, 0] / local[:, 2]
        y = 0.5 * camera.height - camera.focal_pixels * local[:, 1] / local[:, 2]
        title = f"sub {level}" if level is not None else ""
        result.append((float(0.5 * (x.min() + x.max())), float(y.max()) + 3 * OBJECT_LABEL_SCALE, title,
                       f"{faces} triangles"))
    return result


def draw_object_labels(panel, labels) -> None:
    """Write :func:`object_labels` into ``panel`` in place: each title, and its detail in the smaller font under it."""
    for x, top, title, detail in labels:
        if title:
            draw_text(panel, title, x, top, OBJECT_LABEL_SCALE)
            top += (GLYPH_H + 1) * OBJECT_LABEL_SCALE
        draw_text(panel, detail, x, top, OBJECT_DETAIL_SCALE)
