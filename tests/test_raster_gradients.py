"""Gradients of the rasterizer's differentiable frames (Renderer.render_tensor) against finite differences.

One check per class of parameter: BSDF parameters (our plugins and built-ins),
light intensity and position, the ambient radiance, vertex colours, vertex
normals, vertex positions inside the silhouette and at the silhouette. Each
compares the AD directional derivative of a fixed weighted image sum
L = sum(w * I) with the central finite difference of the same frame function,
within a relative error bound stated per parameter (RELATIVE_BOUND).
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade.raster import Renderer, from_mitsuba

MESH = "scenes/meshes/icosphere3.ply"

#: Relative error bound |AD - FD| / |FD| per parameter class. Linear parameters
#: (intensity, ambient, colours, diffuse reflectance) are exact up to float32
#: rounding of the finite difference; nonlinear ones carry the FD's truncation
#: error; the silhouette compares against the exact coverage derivative
#: (finite differences of a 16 x 16 supersampled frame), so it is looser.
RELATIVE_BOUND = {
    "linear": 2e-3,
    "bsdf": 1e-2,
    "light_position": 1e-2,
    "vertex_normals": 2e-2,
    "vertex_positions": 2e-2,
    "silhouette": 5e-2,
}


def scene_xml(bsdf, res=24, light='<rgb name="intensity" value="15"/>', sky=None, shape=None):
    sky_xml = f'<emitter type="constant" id="sky"><rgb name="radiance" value="{sky}"/></emitter>' if sky else ""
    shape = shape or f'<shape type="ply" id="ball"><string name="filename" value="{MESH}"/>{bsdf}</shape>'
    return f"""<scene version="3.0.0">
    <sensor type="perspective"><float name="fov" value="35"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="{res}"/><integer name="height" value="{res}"/></film>
    </sensor>
    <emitter type="point" id="light"><point name="position" x="2" y="2" z="3"/>{light}</emitter>
    {sky_xml}
    {shape}
</scene>"""


def weights(shape, seed=0):
    """A fixed positive weight image: the loss sum(w I) weighs every pixel differently, so that
    a gradient correct only in sum (e.g. a wrong sign in one region) is caught."""
    values = np.random.default_rng(seed).uniform(0.5, 1.5, shape).astype(np.float32)
    return mi.TensorXf(values.ravel(), shape=shape)


def loss_of(image):
    return dr.sum(image * weights(image.shape), axis=None)


def smooth_loss_of(image):
    """A weighted sum with weights that vary smoothly (a ramp in x and y): the antialiasing step
    gives each row's (or column's) coverage change to the one pixel where the edge crosses the row's
    centre line, which is the exact derivative of any weighting that does not vary within a pixel."""
    h, w, c = image.shape
    ys, xs = np.mgrid[0:h, 0:w]
    ramp = (0.5 + xs / w + 0.5 * ys / h).astype(np.float32)
    return dr.sum(image * mi.TensorXf(np.repeat(ramp[..., None], c, -1).ravel(), shape=image.shape), axis=None)


def derivatives(renderer, params, key, direction, step, **render):
    """(AD, FD) directional derivatives of loss_of(frame) along ``direction`` (a NumPy array the size of params[key])."""
    kind = type(params[key])
    base = np.asarray(dr.ravel(params[key]) if not isinstance(params[key], mi.Float) else params[key],
                      np.float64).ravel()

    def set_value(flat):
        value = mi.Float(flat.astype(np.float32))
        params[key] = value if kind is mi.Float else dr.unravel(kind, value)
        params.update()

    variable = mi.Float(base.astype(np.float32))
    dr.enable_grad(variable)
    params[key] = variable if kind is mi.Float else dr.unravel(kind, variable)
    params.update()
    loss = loss_of(renderer.render_tensor(params=params, **render))
    dr.backward(loss)
    ad = float(np.dot(dr.grad(variable).numpy(), direction))
    values = []
    for sign in (1, -1):
        set_value(base + sign * step * direction)
        values.append(float(loss_of(renderer.render_tensor(params=params, **render)).numpy()))
    set_value(base)
    return ad, (values[0] - values[1]) / (2 * step)


def relative_error(ad, fd):
    return abs(ad - fd) / abs(fd)


def load(xml):
    scene = mi.load_string(xml)
    return scene, mi.traverse(scene), Renderer(from_mitsuba(scene))


def key_ending(params, suffix):
    (key,) = [k for k in params.keys() if k.endswith(suffix)]
    return key


# Catches: a BSDF parameter that does not reach the frame (the rasterizer reading a stale copy, a
# detached si), or a wrong derivative through bsdf.eval; our plugins and Mitsuba's built-ins alike.
@pytest.mark.parametrize("bsdf, suffix, step", [
    ('<bsdf type="cooktorrance"><float name="alpha" value="0.3"/></bsdf>', "bsdf.alpha.value", 1e-2),
    ('<bsdf type="phong"><float name="exponent" value="30"/></bsdf>', "bsdf.exponent.value", 0.5),
    ('<bsdf type="phong"><rgb name="diffuse_reflectance" value="0.4, 0.3, 0.2"/></bsdf>',
     "bsdf.diffuse_reflectance.value", 2e-2),
    ('<bsdf type="toon"><rgb name="reflectance" value="0.6"/><float name="smooth" value="0.1"/></bsdf>',
     "bsdf.reflectance.value", 2e-2),
    ('<bsdf type="roughconductor"><float name="alpha" value="0.25"/></bsdf>', "bsdf.alpha.value", 1e-2),
    ('<bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.4, 0.3"/></bsdf>', "bsdf.reflectance.value", 2e-2),
])
def test_bsdf_parameter_gradients_match_finite_differences(bsdf, suffix, step):
    scene, params, renderer = load(scene_xml(bsdf))
    key = key_ending(params, suffix)
    size = dr.width(dr.ravel(params[key])) if not isinstance(params[key], mi.Float) else dr.width(params[key])
    direction = np.linspace(1.0, 0.5, size)
    ad, fd = derivatives(renderer, params, key, direction, step, antialias=False)
    linear = "reflectance" in suffix and "toon" not in bsdf
    assert abs(fd) > 1e-3
    assert relative_error(ad, fd) < RELATIVE_BOUND["linear" if linear else "bsdf"], (ad, fd)


# Catches: the light read from the uploaded NumPy copy instead of the parameters (gradient zero),
# or a missing r^2 / direction term in the light's derivative.
@pytest.mark.parametrize("model", ["bsdf", "classic"])
@pytest.mark.parametrize("suffix, step, bound", [("intensity.value", 0.5, "linear"),
                                                  ("position", 2e-2, "light_position")])
def test_light_gradients_match_finite_differences(model, suffix, step, bound):
    scene, params, renderer = load(scene_xml('<bsdf type="phong"><float name="exponent" value="20"/></bsdf>'))
    key = "light." + suffix
    ad, fd = derivatives(renderer, params, key, np.array([1.0, -0.5, 0.25]), step, model=model, antialias=False)
    assert abs(fd) > 1e-3
    assert relative_error(ad, fd) < RELATIVE_BOUND[bound], (ad, fd)


# Catches: the ambient term or the background (a constant emitter is both) not following the
# emitter's radiance, and the albedo table losing the BSDF's gradient.
def test_ambient_gradient_matches_finite_differences():
    scene, params, renderer = load(scene_xml('<bsdf type="cooktorrance"><float name="alpha" value="0.3"/>'
                                             '<string name="fresnel" value="dielectric"/>'
                                             '<rgb name="diffuse_reflectance" value="0.5"/></bsdf>', sky="0.2"))
    ad, fd = derivatives(renderer, params, "sky.radiance.value", np.array([1.0, 0.5, 0.25]), 2e-2, antialias=False)
    assert relative_error(ad, fd) < RELATIVE_BOUND["linear"], (ad, fd)
    # The BSDF's own parameter through the ambient term alone (light off): the device albedo table.
    params["light.intensity.value"] = mi.Color3f(0.0)
    ad, fd = derivatives(renderer, params, "ball.bsdf.alpha.value", np.array([1.0]), 1e-2, antialias=False)
    assert abs(fd) > 1e-4
    assert relative_error(ad, fd) < RELATIVE_BOUND["bsdf"], (ad, fd)


def mesh_with_colors(bsdf):
    """The icosphere as a Mitsuba mesh with a per-vertex colour attribute (a smooth pattern)."""
    mesh = mi.load_dict({"type": "ply", "filename": MESH, "bsdf": bsdf})
    positions = np.asarray(mi.traverse(mesh)["vertex_positions"]).reshape(-1, 3)
    colors = 0.5 + 0.4 * np.sin(3 * positions)
    mesh.add_attribute("vertex_color", 3, mi.Float(colors.astype(np.float32).ravel()))
    return mesh


# Catches: vertex colours not interpolated with the (differentiable) barycentrics, or ignored.
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_vertex_colour_gradients_match_finite_differences(shading):
    mesh = mesh_with_colors(mi.load_dict({"type": "phong"}))
    scene = mi.load_dict({"type": "scene", "sensor": {
        "type": "perspective", "fov": 35, "to_world": mi.ScalarTransform4f().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
        "film": {"type": "hdrfilm", "width": 24, "height": 24}},
        "light": {"type": "point", "position": [2, 2, 3], "intensity": 15.0}, "ball": mesh})
    params, renderer = mi.traverse(scene), Renderer(from_mitsuba(scene))
    key = "ball.vertex_color"
    direction = np.random.default_rng(1).uniform(-1, 1, dr.width(params[key]))
    ad, fd = derivatives(renderer, params, key, direction, 2e-2, model="classic", shading=shading, antialias=False)
    assert abs(fd) > 1e-3
    assert relative_error(ad, fd) < RELATIVE_BOUND["linear"], (ad, fd)
    # Negative control: the colours do reach the image (zeroing them changes it).
    plain = renderer.render_tensor(model="classic", shading=shading, params=params).numpy()
    params[key] = dr.zeros(mi.Float, dr.width(params[key]))
    assert np.abs(renderer.render_tensor(model="classic", shading=shading, params=params).numpy() - plain).max() > 0.05


# Catches: vertex normals read once at upload (no gradient), or not renormalised after interpolation.
def test_vertex_normal_gradients_match_finite_differences():
    scene, params, renderer = load(scene_xml('<bsdf type="phong"><float name="exponent" value="20"/></bsdf>'))
    key = "ball.vertex_normals"
    direction = np.random.default_rng(2).uniform(-1, 1, dr.width(params[key]))
    ad, fd = derivatives(renderer, params, key, direction, 1e-3, antialias=False)
    assert abs(fd) > 1e-3
    assert relative_error(ad, fd) < RELATIVE_BOUND["vertex_normals"], (ad, fd)


def plane_shape(bsdf, subdivisions=4, size=1.6):
    """A square grid in z = 0 that fills the whole view (no silhouette in the frame), with normals +z."""
    n = subdivisions + 1
    u = np.linspace(-size, size, n)
    xs, ys = np.meshgrid(u, u)
    positions = np.stack([xs.ravel(), ys.ravel(), np.zeros(n * n)], 1)
    faces = []
    for j in range(subdivisions):
        for i in range(subdivisions):
            a = j * n + i
            faces += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh("plane", n * n, len(faces), props, has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(positions.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(np.asarray(faces, np.uint32).ravel())
    params["vertex_normals"] = mi.Float(np.tile([0.0, 0.0, 1.0], n * n).astype(np.float32))
    params.update()
    return mesh


# Catches: barycentrics computed from detached positions (vertex positions then get no interior
# gradient), or a wrong perspective correction in their derivative.
def test_interior_vertex_position_gradients_match_finite_differences():
    bsdf = mi.load_dict({"type": "phong", "exponent": 10.0})
    mesh = plane_shape(bsdf)
    scene = mi.load_dict({"type": "scene", "sensor": {
        "type": "perspective", "fov": 35, "to_world": mi.ScalarTransform4f().look_at([0, 0, 2], [0, 0, 0], [0, 1, 0]),
        "film": {"type": "hdrfilm", "width": 24, "height": 24}},
        "light": {"type": "point", "position": [0.3, 0.2, 1.0], "intensity": 2.0},
        "plane": mesh})
    params, renderer = mi.traverse(scene), Renderer(from_mitsuba(scene))
    key = "plane.vertex_positions"
    # Move interior vertices only, along z (the outline lies outside the frame, so coverage never changes).
    positions = np.asarray(params[key]).reshape(-1, 3)
    direction = np.zeros_like(positions)
    interior = np.all(np.abs(positions[:, :2]) < 1.5, axis=1)
    direction[interior, 2] = np.random.default_rng(3).uniform(-1, 1, interior.sum())
    direction[interior, 0] = np.random.default_rng(4).uniform(-0.2, 0.2, interior.sum())
    ad, fd = derivatives(renderer, params, key, direction.ravel(), 2e-3, model="classic", antialias=False)
    assert abs(fd) > 1e-2
    assert relative_error(ad, fd) < RELATIVE_BOUND["vertex_positions"], (ad, fd)


def silhouette_derivatives(translation, antialias):
    """d/dt of the weighted sum of a flat-coloured sphere's image, translated by t * ``translation``.

    Ambient light only and the classic model: the sphere is one colour over a
    background of another, so the image changes only through its outline.
    Reference: the finite difference of a 16 x 16 supersampled frame (its
    coverage converges to the exact area), with a step of half a pixel.
    """
    scene, params, renderer = load(scene_xml('<bsdf type="phong"><rgb name="diffuse_reflectance" value="0.8"/>'
                                             '<float name="specular_reflectance" value="0"/></bsdf>',
                                             res=32, light='<rgb name="intensity" value="0"/>', sky="0.25"))
    key = "ball.vertex_positions"
    base = mi.Float(params[key])
    t = mi.Float(0.0)
    dr.enable_grad(t)
    params[key] = dr.ravel(dr.unravel(mi.Point3f, base) + mi.Vector3f(*translation) * t)
    loss = smooth_loss_of(renderer.render_tensor(model="classic", params=params, antialias=antialias))
    dr.backward(loss, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)  # without the step: no dependence
    ad = float(dr.grad(t)[0]) if dr.grad_enabled(loss) else 0.0
    step, values = 0.05, []
    for sign in (1, -1):
        params[key] = dr.ravel(dr.unravel(mi.Point3f, base) + mi.Vector3f(*translation) * (sign * step))
        values.append(float(smooth_loss_of(renderer.render_tensor(model="classic", params=params, ssaa=16,
                                                           antialias=False)).numpy()))
    return ad, (values[0] - values[1]) / (2 * step)


# Catches: the silhouette's motion missing from the gradient (visibility is discrete: without the
# antialiasing step the derivative is zero), double-counted edges (both pair directions, or the
# contour's hidden zigzags), or a wrong blend direction (the sign).
@pytest.mark.parametrize("translation", [(1.0, 0.0, 0.0), (0.3, -1.0, 0.0), (0.0, 0.0, 1.0)])
def test_silhouette_gradient_matches_finite_differences_only_with_antialiasing(translation):
    ad, fd = silhouette_derivatives(translation, antialias=True)
    assert abs(fd) > 1.0
    assert relative_error(ad, fd) < RELATIVE_BOUND["silhouette"], (ad, fd)
    # Negative control: the same frame without the antialiasing step has no silhouette term at all.
    plain, _ = silhouette_derivatives(translation, antialias=False)
    assert relative_error(plain, fd) > 0.9, (plain, fd)


# Catches: the antialiasing step changing the image beyond the outline's pixels, or not at all.
def test_antialiasing_changes_only_outline_pixels():
    scene, params, renderer = load(scene_xml('<bsdf type="phong"/>', res=32))
    plain = renderer.render()
    blended = renderer.render_tensor(params=params).numpy()
    assert np.array_equal(renderer.render_tensor(params=params, antialias=False).numpy(), plain)
    changed = np.abs(blended - plain).max(axis=-1) > 1e-6
    covered = plain.max(axis=-1) > 0
    # Every changed pixel is next to a pixel of the other kind (covered vs background).
    padded = np.pad(covered, 1, mode="edge")
    mixed = ((padded[1:-1, :-2] != covered) | (padded[1:-1, 2:] != covered) | (padded[:-2, 1:-1] != covered)
             | (padded[2:, 1:-1] != covered))
    assert changed.any() and np.all(mixed[changed])


# Catches: a parameter compiled into the kernels as a literal (each optimisation step would then
# recompile every kernel it touches): after two warm-up steps of an Adam loop, a step with new
# values of a BSDF parameter, the light, the ambient and the vertex positions finds every kernel
# in the cache.
def test_optimisation_steps_reuse_the_compiled_kernels():
    scene, params, renderer = load(scene_xml('<bsdf type="cooktorrance"><float name="alpha" value="0.3"/></bsdf>',
                                             sky="0.1"))
    keys = ["ball.bsdf.alpha.value", "light.intensity.value", "light.position", "sky.radiance.value",
            "ball.vertex_positions"]
    optimizer = mi.ad.Adam(lr=0.01, params={k: params[k] for k in keys})

    def step():
        params.update(optimizer)
        dr.backward(loss_of(renderer.render_tensor(params=params)))
        optimizer.step()
        dr.eval(optimizer)

    step()
    step()
    before = float(optimizer["ball.bsdf.alpha.value"][0])
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        step()
        history = [e for e in dr.kernel_history() if e["type"] == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert float(optimizer["ball.bsdf.alpha.value"][0]) != before  # the values did change
    assert history
    misses = [e.get("hash") for e in history if not e.get("cache_hit")]
    assert not misses, f"{len(misses)} of {len(history)} kernels recompiled"


# Catches: the module-level convenience losing the AD graph or ignoring the scene's parameters.
def test_module_level_render_tensor_differentiates_the_scene_parameters():
    from mitsuba_shade import raster

    scene = mi.load_string(scene_xml('<bsdf type="phong"/>'))
    params = mi.traverse(scene)
    dr.enable_grad(params["light.intensity.value"])
    image = raster.render_tensor(scene, params)
    dr.backward(dr.sum(image, axis=None))
    grad = dr.grad(params["light.intensity.value"]).numpy().ravel()
    # The image is linear in the intensity: its sum's derivative is the sum at intensity 1 (per channel).
    reference = raster.render_tensor(scene, {"light.intensity.value": mi.Color3f(1.0)}).numpy().sum(axis=(0, 1))
    assert np.allclose(grad, reference, rtol=1e-4)


# Catches: a directional light's irradiance read from the uploaded copy (no gradient) in either model.
@pytest.mark.parametrize("model", ["bsdf", "classic"])
def test_directional_irradiance_gradient_matches_finite_differences(model):
    xml = scene_xml('<bsdf type="phong"><float name="exponent" value="20"/></bsdf>').replace(
        '<emitter type="point" id="light"><point name="position" x="2" y="2" z="3"/><rgb name="intensity" value="15"/>'
        '</emitter>',
        '<emitter type="directional" id="sun"><vector name="direction" x="-1" y="-1" z="-1"/>'
        '<rgb name="irradiance" value="2"/></emitter>')
    scene, params, renderer = load(xml)
    ad, fd = derivatives(renderer, params, "sun.irradiance.value", np.array([1.0, 0.5, 0.25]), 0.1, model=model,
                         antialias=False)
    assert abs(fd) > 1e-3
    assert relative_error(ad, fd) < RELATIVE_BOUND["linear"], (ad, fd)


@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_render_tensor_of_a_face_normals_mesh_equals_render(shading, tmp_path):
    """Catches: render_tensor failing ("gather from an empty array") on an OBJ loaded with face_normals=true,
    whose mi.traverse 'vertex_normals' is an empty buffer that was bound as if it held one normal per vertex.
    The frame must equal Renderer.render's (which uses the mesh's flat normals) and still differentiate the
    vertex positions. Negative control: the same OBJ with vertex normals renders a different Phong frame, so
    the equality is not met by ignoring face_normals."""
    import trimesh

    from mitsuba_shade import raster

    obj = tmp_path / "ball.obj"
    trimesh.creation.icosphere(subdivisions=2).export(obj)
    shape = (f'<shape type="obj" id="ball"><string name="filename" value="{obj}"/>'
             '<boolean name="face_normals" value="{flat}"/><bsdf type="diffuse"/></shape>')
    scene = mi.load_string(scene_xml("", shape=shape.replace("{flat}", "true")))
    params = mi.traverse(scene)
    assert dr.width(params["ball.vertex_normals"]) == 0  # the case: the parameter exists but is empty
    dr.enable_grad(params["ball.vertex_positions"])
    frame = raster.render_tensor(scene, params, shading=shading, antialias=False)
    expected = raster.render(scene, shading, "bsdf")
    assert np.isfinite(frame.numpy()).all() and frame.numpy().max() > 0.05
    assert np.allclose(frame.numpy(), expected, atol=1e-6)
    dr.backward(dr.sum(frame, axis=None))
    grad = dr.grad(params["ball.vertex_positions"]).numpy()
    assert np.isfinite(grad).all() and np.abs(grad).max() > 0
    if shading == "phong":
        smooth = mi.load_string(scene_xml("", shape=shape.replace("{flat}", "false")))
        reference = raster.render(smooth, shading, "bsdf")
        smooth_params = mi.traverse(smooth)
        count = dr.width(smooth_params["ball.vertex_normals"]) // 3
        assert count > 0
        smooth_params["ball.vertex_normals"] = mi.Float(np.tile([0.0, 0.0, 1.0], count).astype(np.float32))
        changed = raster.render_tensor(smooth, smooth_params, shading=shading, antialias=False).numpy()
        assert reference.max() > 0.05 and np.abs(changed - reference).max() > 0.05
