"""Benchmarks of the Dr.Jit rasterizer (not tests: nothing here asserts a time).

Prints, measured in the same run on the same cores:

1. ms/frame at 1024^2, phong frequency, classic model, icospheres of 81,920 and
   327,680 triangles: ours vs Mesa llvmpipe (moderngl, headless EGL, equivalent
   GLSL), both including read-back to host memory, and the ratio (target <= 1);
2. ours vs Mitsuba ray casting the same view (1 spp, ``direct`` integrator);
3. random unconnected small triangles (10^5 and 10^6, overdraw), ours vs llvmpipe;
4. how far from the machine's limit: the bandwidth of a stream copy and the
   rate of a fused multiply-add loop, both in Dr.Jit on these cores, and each
   frame as a multiple of the time those two allow for its work
   (:func:`limit_ms`: its triangles' and samples' bytes at the copy's
   bandwidth, or its flops at the FMA rate, whichever is longer);
5. scaling: time and peak memory vs triangle count and vs resolution, each
   configuration in a fresh process so that its peak RSS is its own, beside
   the estimate the frame's memory check uses
   (:func:`mitsuba_shade.raster.api.frame_memory_estimate`).

Usage: ``.venv/bin/python bench/bench_raster.py [--large] [--repeat N] [--skip-scaling] [--profile]``.
``--profile`` prints, under each comparison, the kernel time of each stage of
our frame (transform and clip, z-buffer and visibility, shading and layout,
read-back), each stage evaluated on its own.
``--large`` adds 5.2M triangles and 4096^2 to the scaling table.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

import mitsuba_shade  # noqa: F401  (LLVM set-up before drjit)
import drjit as dr
import mitsuba as mi
from _timing import spread, timed_pair

#: The view and material shared by every renderer in the comparison.
EYE, TARGET, UP, FOV = (0.0, 0.0, 3.2), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 45.0
LIGHT_POSITION, LIGHT_INTENSITY = (4.0, 5.0, 6.0), 1.0
KD, KS, SHININESS = (0.6, 0.3, 0.2), (0.3, 0.3, 0.3), 40.0
AMBIENT = 0.05


def icosphere(subdivisions):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    vertices = np.asarray(mesh.vertices, np.float32)
    return vertices, np.asarray(mesh.faces, np.uint32)


def timed(fn, repeat):
    fn()
    fn()  # warm: kernels compiled and cached
    times = []
    for _ in range(repeat):
        dr.sync_thread()
        start = time.perf_counter()
        fn()
        dr.sync_thread()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)




def random_triangles(count, seed=0):
    """``count`` unconnected triangles of a few pixels each at 1024^2, scattered through the view volume
    in front of the sphere's place (depth overlap: overdraw), random windings; normals = unit positions."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, (count, 1, 3)) * np.array([1.2, 1.2, 1.0])
    corners = centres + rng.normal(0.0, 0.006, (count, 3, 3))  # ~2-4 pixel edges at this distance
    vertices = corners.reshape(-1, 3).astype(np.float32)
    return vertices, np.arange(3 * count, dtype=np.uint32).reshape(-1, 3)


def ours(vertices, faces, size, cull=False):
    renderer = _renderer(vertices, faces, size)
    return lambda: renderer.render("phong", "classic", cull_backfaces=cull)


def _renderer(vertices, faces, size):
    from mitsuba_shade import raster

    normals = vertices / np.maximum(np.linalg.norm(vertices, axis=1, keepdims=True), 1e-12)
    mesh = raster.Mesh(vertices, faces, normals)  # unit sphere: the normal is the position
    camera = raster.Camera.look_at(EYE, TARGET, UP, FOV, size, size)
    material = raster.Material(kd=np.array(KD), ks=np.array(KS), shininess=SHININESS)
    scene = raster.RasterScene([mesh], [material], [raster.Light("point", LIGHT_POSITION, LIGHT_INTENSITY)],
                               camera, ambient=np.full(3, AMBIENT))
    return raster.Renderer(scene)


VERTEX_SHADER = """
#version 330
uniform mat4 mvp;
in vec3 in_position;
in vec3 in_normal;
out vec3 v_position;
out vec3 v_normal;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    gl_Position = mvp * vec4(in_position, 1.0);
}
"""

FRAGMENT_SHADER = """
#version 330
uniform vec3 eye, light_position, kd, ks;
uniform float shininess, light_intensity, ambient;
in vec3 v_position;
in vec3 v_normal;
out vec4 color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 l = normalize(light_position - v_position);
    vec3 v = normalize(eye - v_position);
    vec3 h = normalize(l + v);
    float ln = dot(l, n);
    float spec = ln > 0.0 ? pow(max(dot(n, h), 0.0), shininess) : 0.0;
    color = vec4(kd * ambient + light_intensity * (kd * max(ln, 0.0) + ks * spec), 1.0);
}
"""


def perspective_matrix(fov, aspect, near, far):
    f = 1 / np.tan(np.radians(fov) / 2)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)], [0, 0, -1, 0]])


def look_at_matrix(eye, target, up):
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    side = np.cross(forward, up)
    side /= np.linalg.norm(side)
    true_up = np.cross(side, forward)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = side, true_up, -forward
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def llvmpipe(vertices, faces, size, cull=False):
    import moderngl

    ctx = moderngl.create_standalone_context(backend="egl")
    program = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
    mvp = perspective_matrix(FOV, 1.0, 0.01, 100.0) @ look_at_matrix(EYE, TARGET, UP)
    program["mvp"].write(mvp.T.astype("f4").tobytes())
    for name, value in (("eye", EYE), ("light_position", LIGHT_POSITION), ("kd", KD), ("ks", KS)):
        program[name].value = tuple(value)
    program["shininess"].value, program["light_intensity"].value = SHININESS, LIGHT_INTENSITY
    program["ambient"].value = AMBIENT
    normals = vertices / np.maximum(np.linalg.norm(vertices, axis=1, keepdims=True), 1e-12)
    interleaved = np.hstack([vertices, normals]).astype("f4")  # position, normal (as ours)
    vao = ctx.vertex_array(program, [(ctx.buffer(interleaved.tobytes()), "3f 3f", "in_position", "in_normal")],
                           ctx.buffer(faces.astype("u4").tobytes()), index_element_size=4)
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((size, size), 3, dtype="f4")],
                          depth_attachment=ctx.depth_texture((size, size)))

    def frame():
        fbo.use()
        ctx.enable(moderngl.DEPTH_TEST | (moderngl.CULL_FACE if cull else 0))
        if not cull:
            ctx.disable(moderngl.CULL_FACE)
        fbo.clear(0.0, 0.0, 0.0, 1.0)
        vao.render(moderngl.TRIANGLES)
        return np.frombuffer(fbo.read(components=3, dtype="f4"), np.float32).reshape(size, size, 3)

    return frame, ctx.info.get("GL_RENDERER", "?")


def machine_limits(repeat=5):
    """(bytes/s of a stream copy, flop/s of a fused multiply-add loop), measured in Dr.Jit on these cores.

    The copy reads and writes 2^25 floats (256 MB of traffic: far beyond the caches); the FMA kernel runs
    8 independent chains of 128 FMAs per lane (enough to fill the FMA pipelines), 2 flops each.
    """
    n = 1 << 25
    source = dr.arange(mi.Float, n)
    dr.eval(source)
    one = dr.opaque(mi.Float, 1.0)  # opaque: the kernel cannot fold the multiplication away

    def copy():
        dr.eval(source * one)

    lanes, chains, steps = 1 << 20, 8, 128
    a, b = dr.opaque(mi.Float, 0.999), dr.opaque(mi.Float, 1e-3)

    def fma():
        x = [dr.arange(mi.Float, lanes) * 1e-6 + k for k in range(chains)]
        for _ in range(steps):
            x = [dr.fma(v, a, b) for v in x]
        dr.eval(sum(x[1:], x[0]))

    bandwidth = 8 * n / (timed(copy, repeat) * 1e-3)
    flops = 2 * lanes * chains * steps / (timed(fma, repeat) * 1e-3)
    return bandwidth, flops


#: The least work a frame needs, for :func:`limit_ms`: bytes read per triangle (3 indices) and per
#: vertex (position and normal), bytes written per sample (64-bit z-buffer key) and per pixel (the
#: read-back colour), flops per triangle (edge and 1/z setup), per bounding-box sample tested (three
#: edge functions, the 1/z plane) and per covered sample shaded (barycentrics, two interpolated
#: vectors, three normalisations, the Blinn-Phong terms).
BYTES_PER_TRIANGLE, BYTES_PER_VERTEX, BYTES_PER_SAMPLE, BYTES_PER_PIXEL = 12, 24, 8, 12
FLOPS_PER_TRIANGLE, FLOPS_PER_TESTED, FLOPS_PER_SHADED = 60, 12, 90


def frame_work(vertices, faces, size, cull):
    """(triangles, vertices, bounding-box samples, covered samples) of one of our frames."""
    from mitsuba_shade import raster
    from mitsuba_shade.raster import pipeline

    camera = raster.Camera.look_at(EYE, TARGET, UP, FOV, size, size)
    p = pipeline.to_camera(mi.Point3f(*(mi.Float(vertices[:, k]) for k in range(3))), camera.world_to_camera)
    x, y, inv_z = pipeline.project(p, camera.focal_pixels, size, size)
    f = [mi.UInt32(faces[:, k]) for k in range(3)]
    triangles = pipeline.ScreenTriangles.gather(x, y, inv_z, f, size, size, cull)
    tested = int(dr.sum(mi.UInt32(triangles.count))[0])
    visibility = pipeline.rasterize(x, y, inv_z, f, size, size, camera.near, camera.far, cull)
    return len(faces), len(vertices), tested, dr.width(visibility.covered)


def stage_profile(vertices, faces, size, cull, repeat=5):
    """Kernel time (ms, the fastest of ``repeat`` frames) of each stage of one of our frames, each stage
    evaluated on its own: where the frame's time goes."""
    from mitsuba_shade.raster import pipeline

    renderer = _renderer(vertices, faces, size)
    camera, device = renderer.scene.camera, renderer.device
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    best = {}
    try:
        for _ in range(repeat + 1):  # the first frame compiles
            times = {}

            def stage(name, fn):
                dr.kernel_history()
                dr.sync_thread()
                result = fn()
                dr.sync_thread()
                times[name] = sum(k.get("execution_time", 0.0) for k in dr.kernel_history())
                return result

            def transform():
                p = pipeline.to_camera(device.positions, camera.world_to_camera)
                geometry = pipeline.clip(p, device.faces, camera.near, camera.far, camera.focal_pixels,
                                         camera.width, camera.height)
                x, y, inv_z = pipeline.project(geometry.positions, camera.focal_pixels, camera.width, camera.height)
                dr.eval(x, y, inv_z, geometry.faces)
                return geometry, (x, y, inv_z)

            geometry, (x, y, inv_z) = stage("transform+clip", transform)
            visibility = stage("z-buffer+visibility", lambda: pipeline.rasterize(
                x, y, inv_z, geometry.faces, camera.width, camera.height, camera.near, camera.far, cull,
                renderer.options))

            def shading():
                colors = renderer.shade_samples(geometry, visibility, "phong", "classic")
                image = pipeline.interleaved_image(colors, visibility, renderer.scene.background)
                dr.eval(image)
                return image

            image = stage("shading+layout", shading)
            stage("read-back", lambda: image.numpy())
            for name, value in times.items():
                best[name] = min(best.get(name, float("inf")), value)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    return best


def limit_ms(work, size, limits):
    """The time (ms) the machine's limits allow for a frame's ``work`` (:func:`frame_work`)."""
    triangles, vertices, tested, covered = work
    bandwidth, flops = limits
    memory = (triangles * BYTES_PER_TRIANGLE + vertices * BYTES_PER_VERTEX + size * size * BYTES_PER_SAMPLE
              + size * size * BYTES_PER_PIXEL) / bandwidth
    compute = (triangles * FLOPS_PER_TRIANGLE + tested * FLOPS_PER_TESTED + covered * FLOPS_PER_SHADED) / flops
    return 1e3 * max(memory, compute)


def compare_with_llvmpipe(label, vertices, faces, cull, repeat, limits, profile=False):
    """One row: ours and llvmpipe alternately, their ratio, and ours as a multiple of the limit."""
    ours_frame = ours(vertices, faces, 1024, cull)
    try:
        frame, renderer_name = llvmpipe(vertices, faces, 1024, cull)
        ours_times, gl_times = timed_pair(ours_frame, frame, repeat)
        ratio = statistics.median(ours_times) / statistics.median(gl_times)
        gl_text = f"llvmpipe {spread(gl_times)}  ratio {ratio:5.2f}"
    except Exception as exc:  # no EGL/moderngl: say so, keep the other figures
        ours_times, renderer_name = [timed(ours_frame, repeat)], None
        gl_text = f"llvmpipe unavailable ({type(exc).__name__}: {exc})"
    bound = limit_ms(frame_work(vertices, faces, 1024, cull), 1024, limits)
    print(f"  {label:26s} cull={'on ' if cull else 'off'}  ours {spread(ours_times)}  {gl_text}  "
          f"limit {bound:5.2f} ms: ours {statistics.median(ours_times) / bound:5.1f}x", flush=True)
    if profile:
        stages = stage_profile(vertices, faces, 1024, cull)
        print("      kernel ms by stage: " + ", ".join(f"{name} {ms:.2f}" for name, ms in stages.items()), flush=True)
    return renderer_name


def mitsuba_raycast(vertices, faces, size):
    from mitsuba_shade.raster.scene import Mesh, to_mitsuba_mesh

    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": list(KD)},
                         "specular_reflectance": {"type": "rgb", "value": list(KS)}, "exponent": SHININESS})
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "direct"},
        "sensor": {"type": "perspective", "fov": FOV, "to_world": mi.ScalarTransform4f().look_at(EYE, TARGET, UP),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "light": {"type": "point", "position": list(LIGHT_POSITION), "intensity": LIGHT_INTENSITY},
        "sphere": to_mitsuba_mesh(Mesh(vertices, faces, vertices), bsdf),
    })
    return lambda: np.asarray(mi.render(scene, spp=1))


def scaling_child(kind, count, size):
    """One scaling configuration, in this (fresh) process: prints JSON. ``kind`` 'ico' (``count``
    subdivisions) or 'random' (``count`` triangles)."""
    from mitsuba_shade.raster.api import frame_memory_estimate

    vertices, faces = icosphere(count) if kind == "ico" else random_triangles(count)
    # Start the peak afresh here (Linux: "5" > clear_refs resets VmHWM), or the
    # import-time peak of Mitsuba and LLVM hides what the frame itself adds.
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass
    baseline = _rss_kb("VmRSS") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    ms = timed(ours(vertices, faces, size), 3)
    peak = _rss_kb("VmHWM") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    estimate = frame_memory_estimate(size, size, 1, triangles=len(faces), vertices=len(vertices))
    print(json.dumps({"kind": kind, "triangles": len(faces), "vertices": len(vertices), "size": size, "ms": ms,
                      "peak_mb": peak / 1024, "growth_mb": (peak - baseline) / 1024, "estimate_mb": estimate / 2 ** 20}))


def _rss_kb(field):
    """A memory figure of this process from /proc/self/status, in kB (None off Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def scaling(configs):
    rows = []
    for kind, count, size in configs:
        out = subprocess.run([sys.executable, __file__, "--child", kind, str(count), str(size)],
                             capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        verdict = "ok" if r["estimate_mb"] >= r["growth_mb"] else "ESTIMATE OPTIMISTIC"
        print(f"  {r['kind']:6s} {r['triangles']:>9,d} tris  {r['size']:>5d}^2  {r['ms']:9.1f} ms  "
              f"peak RSS {r['peak_mb']:7.0f} MB (+{r['growth_mb']:.0f} MB over the loaded mesh and libraries; "
              f"memory check's estimate {r['estimate_mb']:.0f} MB: {verdict})", flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--large", action="store_true", help="add 5.2M triangles and 4096^2 to the scaling table")
    parser.add_argument("--repeat", type=int, default=7, help="timed frames per measurement (median)")
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    parser.add_argument("--skip-scaling", action="store_true", help="only the comparisons")
    parser.add_argument("--profile", action="store_true",
                        help="under each comparison, the kernel time of each stage of our frame")
    args = parser.parse_args()
    mi.set_variant("llvm_ad_rgb")
    if args.child:
        scaling_child(args.child[0], int(args.child[1]), int(args.child[2]))
        return
    print(f"cores: {os.cpu_count()}, drjit {dr.__version__}, mitsuba {mi.__version__}, variant {mi.variant()}, "
          f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    limits = machine_limits()
    print(f"limits: stream copy {limits[0] / 1e9:.1f} GB/s, FMA loop {limits[1] / 1e9:.1f} GFLOP/s "
          f"(Dr.Jit, {os.cpu_count()} cores)")
    print("1024^2, phong frequency, classic model, median ms/frame [min-max] including read-back to host memory "
          "(llvmpipe timed alternately with ours; ratio = ours/llvmpipe; limit: what the copy and FMA rates "
          "allow for the frame's triangles and samples)")
    renderer_name = None
    for subdivisions in (6, 7):
        vertices, faces = icosphere(subdivisions)
        for cull in (False, True):
            renderer_name = compare_with_llvmpipe(f"icosphere {len(faces):>9,d} tris", vertices, faces, cull,
                                                  args.repeat, limits, args.profile) or renderer_name
    for count in (10 ** 5, 10 ** 6):
        vertices, faces = random_triangles(count)
        compare_with_llvmpipe(f"random    {count:>9,d} tris", vertices, faces, False, args.repeat, limits, args.profile)
    vertices, faces = icosphere(8)
    compare_with_llvmpipe(f"icosphere {len(faces):>9,d} tris", vertices, faces, False, args.repeat, limits, args.profile)
    print(f"  (llvmpipe: {renderer_name})")
    for subdivisions in (6, 7):
        vertices, faces = icosphere(subdivisions)
        ours_times, rc_times = timed_pair(ours(vertices, faces, 1024), mitsuba_raycast(vertices, faces, 1024),
                                          max(3, args.repeat // 2))
        ratio = statistics.median(ours_times) / statistics.median(rc_times)
        print(f"  {len(faces):>7,d} tris  ours {spread(ours_times)}   Mitsuba ray casting (direct, 1 spp) "
              f"{spread(rc_times)}   ratio ours/Mitsuba {ratio:5.2f}", flush=True)
    if args.skip_scaling:
        return
    print("scaling vs triangle count (1024^2):")
    subdivisions = [3, 4, 5, 6, 7, 8] + ([9] if args.large else [])
    scaling([("ico", s, 1024) for s in subdivisions] + [("random", 10 ** 6, 1024)])
    print("scaling vs resolution (81,920 triangles):")
    sizes = [256, 512, 1024, 2048] + ([4096] if args.large else [])
    scaling([("ico", 6, s) for s in sizes])


if __name__ == "__main__":
    main()
