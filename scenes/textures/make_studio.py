"""Regenerate ``studio.exr``, the studio environment map of the scenes (writes beside this file).

    .venv/bin/python scenes/textures/make_studio.py

The map is :func:`mitsuba_shade.environment.studio_map` (256 x 128 texels, a
gradient and three softboxes; its docstring gives the layout and the envmap
convention), stored as RGB half-float EXR, linear radiance (about 18 kB).
scenes/environments/studio.xml lights a scene with it (``-D environment=studio``).
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> None:
    import mitsuba as mi

    from mitsuba_shade.environment import studio_map

    mi.set_variant("scalar_rgb")
    bitmap = mi.Bitmap(studio_map()).convert(component_format=mi.Struct.Type.Float16)
    path = HERE / "studio.exr"
    bitmap.write(str(path))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
