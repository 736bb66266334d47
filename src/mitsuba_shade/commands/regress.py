"""``mitsuba-shade regress``: render scenes at a small fixed size and compare them with stored references."""

from __future__ import annotations

import glob
import json
import shlex
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.errors import InputError
from mitsuba_shade.commands._common import (MAX_UINT32, PROG, ProgressBar, add_force_argument, add_variant_argument,
                                            bounded_int, use_variant)

HELP = "regression renders: path tracer and rasterizer against stored references"
DESCRIPTION = ("Render each scene (default: every scenes/*.xml) with the path tracer (fixed seed and spp, "
               "the film scaled to 64 px wide) and the rasterizer's 3 frequencies x 3 models, and compare "
               "each image with its reference in scenes/references/: the path-traced image by a per-pixel "
               "Welch t-test against the reference's noise (fails when more than 0.25% of its pixel-channels "
               "fail their Šidák-corrected level of 0.01), the "
               "rasterized ones to a float tolerance. Prints one table; exit status 1 on any failure, with "
               "the image, the reference and a difference on the row's threshold scale (with NVIDIA FLIP beside it, "
               "when installed) written into --out. --update (re)creates the references and says which it created "
               "or replaced, keeping each scene's recorded settings; nothing else writes them. A scene whose film "
               "or aspect changed since its reference is reported as 'reference is stale'.")

#: Where the curated scenes live (the default scene set).
SCENES = Path(__file__).resolve().parents[3] / "scenes"


def add_arguments(parser) -> None:
    parser.add_argument("scenes", nargs="*", metavar="SCENE.xml | GLOB",
                        help="scene files or glob patterns (default: every scenes/*.xml)")
    parser.add_argument("--references", metavar="DIR", help="reference folder (default: scenes/references)")
    parser.add_argument("--out", metavar="DIR", default="out/regress",
                        help="where failures' image, reference and difference PNGs go (default: out/regress)")
    parser.add_argument("--update", action="store_true",
                        help="render and store new references (creates missing ones, replaces existing ones)")
    add_variant_argument(parser)
    parser.add_argument("-D", dest="defines", action="append", default=[], metavar="name=value",
                        help="set the scene parameter $name (repeatable), as render has; on top of the values "
                             "recorded with the references (with --update: recorded for the next runs)")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32),
                        help="samples per pixel of the test render (default: the one recorded with the references)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=bounded_int(1, 1024), metavar="N",
                       help="render scenes in N local processes")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="render scenes on an existing Dask cluster, e.g. tcp://host:8786")
    parser.add_argument("--json", metavar="OUT", help="also write the rows as JSON")
    add_force_argument(parser, "existing --json and --out files")


def expand_scenes(patterns) -> list[Path]:
    """Scene files and glob patterns -> paths (a pattern matching nothing is an error)."""
    if not patterns:
        found = sorted(SCENES.glob("*.xml"))
        if not found:
            raise InputError(f"no scenes in '{SCENES}'; name the scene files to run")
        return found
    paths = []
    for pattern in patterns:
        if glob.has_magic(pattern):
            matches = sorted(Path(p) for p in glob.glob(pattern))
            if not matches:
                raise InputError(f"'{pattern}' matches no scene file")
            paths += matches
        else:
            paths.append(Path(pattern))
    return paths


def update_command(scene_paths, references, defines: dict | None = None, variant: str | None = None) -> str:
    """The command that (re)creates the references of ``scene_paths``, repeating ``--references`` when not the
    default, and ``-D`` and ``--variant`` when given (the ``fix`` of :func:`mitsuba_shade.compare.regress.run_regression`).

    A hint without the user's folder, pasted, would rewrite the repository's own ``scenes/references``.
    """
    # start-up: ~300 ms here: every command would pay it at the top
    from mitsuba_shade.compare.regress import REFERENCES

    words = [PROG, "regress", *(str(s) for s in scene_paths), "--update"]
    for name, value in (defines or {}).items():
        words += ["-D", f"{name}={value}"]
    if Path(references).resolve() != REFERENCES.resolve():
        words += ["--references", str(references)]
    if variant is not None:
        words += ["--variant", variant]
    return " ".join(shlex.quote(w) for w in words)


def run(args) -> int:
    # start-up: ~300 ms here (the rasterizer): every command would pay it at the top
    from mitsuba_shade.compare import regress

    defines = io.parse_defines(args.defines)
    scenes = expand_scenes(args.scenes)
    for scene in scenes:
        io.check_scene_path(scene)
    references = Path(args.references) if args.references else regress.REFERENCES
    out = Path(args.out)
    if args.json:
        io.check_output(args.json, args.force, extensions=(".json",))
    if out.exists() and not out.is_dir():
        raise io.InputError(f"--out '{out}' is a file; give a folder")
    if not args.force and not args.update:
        clash = next((p for p in regress.picture_names(out, scenes) if p.exists()), None)
        if clash is not None:
            raise io.InputError(f"'{clash}' exists (from an earlier run); pass --force to overwrite it, "
                                "or choose another --out")
    regress.check_reference_folder(references, [s.stem for s in scenes], args.update)
    use_variant(args.variant, jit_only="rgb")
    with ProgressBar("regress", unit="scene") as progress:
        rows = regress.run_regression(scenes, references, out=out, update=args.update, variant=args.variant,
                                      spp=args.spp, workers=args.workers, scheduler=args.scheduler,
                                      defines=defines, progress=progress, fix=update_command)
    print(regress.format_table(rows))
    failed = [r for r in rows if not r.passed]
    if args.json:
        with io.atomic_output(args.json, args.force) as tmp:
            Path(tmp).write_text(json.dumps(regress.rows_to_json(rows), indent=1) + "\n")
        print(f"wrote {args.json}")
    if failed:
        print(f"{len(failed)} of {len(rows)} rows failed:")
        for r in failed:
            if r.stale:
                print(f"  {r.scene}: {r.note}")
            else:
                print(f"  {r.scene} {r.mode}: {r.image}, {r.reference}, {r.difference}")
        changed = [s for s in scenes if s.stem in {r.scene for r in failed if not r.stale}]
        if changed:
            print(f"if the change is meant, accept it with: {update_command(changed, references, defines)}")
        return 1
    return 0
