"""Extending the house: a new material kind and a new shape kind, each one module plus a table
entry, rendered without editing ``world``, ``trace`` or ``render``; and the change of frame by
declared field kinds."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from plane_shape import PLANES, Plane

import raytrace as rt
from raytrace import frames, hittable, kinds
from raytrace.scene import CameraSettings, ConstantSky, Scene, scene_from_dict, scene_to_dict

# --- a new material kind: a light ------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class DiffuseLight:
    """The book's next material (book 2): it emits ``emit`` and scatters nothing."""

    emit: tuple = dataclasses.field(metadata={"check": "radiance"})


LIGHT = kinds.MaterialKind("diffuse_light", DiffuseLight, emit=lambda rec, p: p["emit"])


@pytest.fixture
def light_kind():
    rt.register_material(LIGHT)
    yield LIGHT
    kinds.unregister_material(LIGHT.name)


@pytest.fixture
def plane_kind():
    rt.register_shape(PLANES)
    yield PLANES
    hittable.unregister_shape(PLANES.key)


def _ball_camera(width=24):
    return CameraSettings(
        image_width=width, aspect_ratio=1.0, vfov=40.0, lookfrom=(0.0, 0.0, 4.0),
        lookat=(0.0, 0.0, 0.0), samples_per_pixel=4, max_depth=5,
    )  # fmt: skip


def _disk_masks(height, width, radius_px):
    jj, ii = np.mgrid[0:height, 0:width]
    dist = np.hypot(ii + 0.5 - width / 2, jj + 0.5 - height / 2)
    return dist < radius_px - 1.0, dist > radius_px + 1.0


def test_a_registered_light_renders_its_emission_exactly(light_kind, key):
    emit = (4.0, 2.0, 0.5)
    scene = Scene(
        _ball_camera(), (rt.Sphere((0.0, 0.0, 0.0), 1.0, DiffuseLight(emit)),),
        ConstantSky((0.0, 0.0, 0.0)),
    )  # fmt: skip
    # The scene file knows the new kind by its table entry: parse, write, read back.
    doc = scene_to_dict(scene)
    assert doc["spheres"][0]["material"] == {"type": "diffuse_light", "emit": list(emit)}
    assert scene_from_dict(doc) == scene
    with pytest.raises(rt.SceneError, match=r"spheres\[0\]\.material\.emit\[1\]: must be >= 0"):
        doc["spheres"][0]["material"]["emit"] = [1.0, -1.0, 0.0]
        scene_from_dict(doc)

    _, world = rt.prepare(scene)
    assert world.kinds == ("diffuse_light",)
    image = np.asarray(rt.render(None, scene, key))
    radius_px = np.tan(np.arcsin(0.25)) / (2 * np.tan(np.radians(20.0)) / 24)
    inside, outside = _disk_masks(24, 24, radius_px)
    np.testing.assert_array_equal(
        image[inside], np.broadcast_to(np.float32(emit), (inside.sum(), 3))
    )
    np.testing.assert_array_equal(image[outside], 0.0)


def test_a_kernel_with_a_kind_of_its_own_is_never_kept_across_processes(light_kind, key, tmp_path):
    """The kept kernels' key covers raytrace's own source only (``cache.compiled``): a kernel
    holding this file's light would outlive an edit of it, so it is compiled in every process."""
    light = Scene(_ball_camera(8), (rt.Sphere((0.0, 0.0, 0.0), 1.0, DiffuseLight((1.0, 1.0, 1.0))),),
                  ConstantSky((0.0, 0.0, 0.0)))  # fmt: skip
    folder = tmp_path / "cache"
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(folder))
    try:
        with jax.debug_key_reuse(False):
            rt.render(None, light, key, 1, 2)
            assert not list(folder.glob("raytrace-executables/*.bin"))
            rt.render(None, rt.builtin_scene("lesson_camera").with_camera(image_width=8), key, 1, 2)
            assert len(list(folder.glob("raytrace-executables/*.bin"))) == 2  # built-in kinds: kept
    finally:
        jax.config.update("jax_compilation_cache_dir", old)


def test_a_light_seen_in_a_mirror_is_attenuated_by_it(light_kind, key):
    """Emission is gathered at any bounce, times the throughput so far."""
    scene = Scene(
        _ball_camera(),
        (rt.Sphere((0.0, 0.0, 0.0), 1.0, rt.Metal((0.5, 0.5, 0.5), 0.0)),
         rt.Sphere((0.0, 0.0, 10.0), 5.0, DiffuseLight((2.0, 2.0, 2.0)))),  # behind the camera
        ConstantSky((0.0, 0.0, 0.0)),
    )  # fmt: skip
    image = np.asarray(rt.render(None, scene, key))
    assert image[12, 12] == pytest.approx([1.0, 1.0, 1.0])  # the mirror's centre shows the light


def test_scenes_without_a_light_trace_no_emission():
    """With the light kind in the table, a scene that does not use it traces the same
    computation as before: no emission code, no scatter for it."""
    scene = rt.builtin_scene("white_furnace").with_camera(image_width=4)

    def equations():
        camera, world = rt.prepare(scene)
        path = rt.trace.camera_path(rt.get_ray(camera, jax.random.key(0), 1, 1), 3)
        return len(jax.make_jaxpr(rt.trace.bounce)(world, jax.random.key(1), path).jaxpr.eqns)

    before = equations()
    rt.register_material(LIGHT)
    try:
        assert equations() == before
        _, world = rt.prepare(scene)
        assert world.kinds == ("lambertian",) and "emit" in world.materials.params
    finally:
        kinds.unregister_material(LIGHT.name)


def test_an_unknown_material_type_names_the_kinds_in_the_table(light_kind):
    doc = scene_to_dict(rt.builtin_scene("white_furnace"))
    doc["spheres"][0]["material"] = {"type": "difuse_light", "emit": [1, 1, 1]}
    with pytest.raises(rt.SceneError, match="did you mean 'diffuse_light'"):
        scene_from_dict(doc)


# --- a new material kind with a random choice: its gradient comes from its own chance --------


@dataclasses.dataclass(frozen=True)
class Soot:
    """Lambertian, except that a ray is absorbed outright with chance ``absorb``: a discrete
    random choice, which the kind reports in ``Scattered.chance`` (the gradient needs it)."""

    albedo: tuple = dataclasses.field(metadata={"check": "color"})
    absorb: float = dataclasses.field(metadata={"check": "nonnegative"})


def _soot_scatter(samples, ray_direction, rec, params):
    absorbed = samples.uniform < params["absorb"]
    direction = rec.normal + samples.unit_vector
    chance = jnp.where(absorbed, params["absorb"], 1.0 - params["absorb"])
    return kinds.Scattered(direction, params["albedo"], ~absorbed, jnp.bool_(False), chance)


SOOT = kinds.MaterialKind("soot", Soot, _soot_scatter, samples=("unit_vector", "uniform"))


@pytest.fixture
def soot_kind():
    rt.register_material(SOOT)
    yield SOOT
    kinds.unregister_material(SOOT.name)


def test_a_new_random_choice_gets_an_unbiased_gradient(soot_kind):
    """The expected image is ``(1 - absorb)`` times the matte one, so it falls linearly as
    ``absorb`` grows; every sample's colour jumps where its random number crosses ``absorb``, so
    the per-sample derivative alone is 0. With the kind's own ``chance`` the renderer adds the
    choice's score: over independent keys the gradient's mean matches a central difference of
    the mean image (step 0.05, wide enough to average the jumps). Nothing in ``differentiable``
    or ``trace`` names the kind."""
    from raytrace import differentiable as d

    scene = Scene(
        CameraSettings(image_width=12, aspect_ratio=1.0, vfov=40.0, lookfrom=(0.0, 0.0, 3.0),
                       lookat=(0.0, 0.0, 0.0)),
        (rt.Sphere((0.0, 0.0, 0.0), 0.9, Soot((0.8, 0.6, 0.4), 0.3)),),
        rt.GradientSky(),
    )  # fmt: skip
    params = d.scene_params(scene)
    name, h = "materials.absorb", 0.05

    def loss(p, key):
        return jnp.mean(d.render_differentiable(p, key, 16, 3))

    grad, value = jax.jit(jax.grad(loss)), jax.jit(loss)
    keys = jax.random.split(jax.random.key(13), 8)
    plus, minus = params.replace(**{name: [0.3 + h]}), params.replace(**{name: [0.3 - h]})
    ad = np.asarray([float(grad(params, k).get(name)[0]) for k in keys])
    fd = np.asarray([(float(value(plus, k)) - float(value(minus, k))) / (2 * h) for k in keys])
    stderr = np.hypot(ad.std(), fd.std()) / np.sqrt(len(keys))
    assert ad.mean() < -5 * ad.std() / np.sqrt(len(keys))  # darker as more is absorbed
    assert abs(ad.mean() - fd.mean()) < 4 * stderr, (ad, fd)
    # ... and the image itself is the wavefront's: the weight is exactly 1.
    image = jax.jit(d.render_differentiable, static_argnums=(2, 3))(params, jax.random.key(1), 4, 3)
    np.testing.assert_allclose(image, rt.render(None, scene, jax.random.key(1), 4, 3), atol=1e-4)


# --- a new shape kind: planes (tests/plane_shape.py) -------------------------------------------


def _plane_scene(material, *extra, lookfrom=(0.0, 3.0, 0.5), offset=(0.0, 0.0, 0.0)):
    at = np.add(lookfrom, offset)
    camera = CameraSettings(
        image_width=16, aspect_ratio=1.0, vfov=60.0, lookfrom=tuple(at),
        lookat=tuple(np.add((0.0, 0.0, 0.0), offset)), samples_per_pixel=8, max_depth=6,
    )  # fmt: skip
    plane = Plane(tuple(np.add((0.0, 0.0, 0.0), offset)), (0.0, 1.0, 0.0), material)
    return Scene(camera, (), ConstantSky(), shapes=(plane,)).with_objects((plane, *extra))


def test_a_registered_plane_is_a_furnace_floor(plane_kind, key):
    """A Lambertian floor under a white sky: every bounce off it goes up to the sky, so every
    pixel is exactly its albedo; moving the whole scene far away changes nothing."""
    scene = _plane_scene(rt.Lambertian((0.5, 0.25, 0.75)))
    doc = scene_to_dict(scene)
    assert doc["planes"][0]["normal"] == [0.0, 1.0, 0.0] and doc["spheres"] == []
    assert scene_from_dict(doc) == scene
    image = np.asarray(rt.render(None, scene, key))
    np.testing.assert_allclose(image, np.broadcast_to([0.5, 0.25, 0.75], image.shape), atol=1e-6)
    far = _plane_scene(rt.Lambertian((0.5, 0.25, 0.75)), offset=(1e6, -1e6, 1e6))
    np.testing.assert_allclose(np.asarray(rt.render(None, far, key)), image, atol=1e-6)
    _, world = rt.prepare(far)
    assert np.abs(np.asarray(world.shapes[0].point)).max() < 10  # moved into the camera's frame


def test_planes_and_spheres_share_one_nearest_hit_and_one_numbering(plane_kind, key):
    """A black mirror ball resting on the floor: its pixels are exactly 0 (the ball, not the
    floor behind it, is the nearest hit, and the ball's material is the ball's)."""
    ball = rt.Sphere((0.0, 0.5, 0.0), 0.5, rt.Metal((0.0, 0.0, 0.0), 0.0))
    scene = _plane_scene(rt.Lambertian((0.5, 0.5, 0.5)), ball)
    assert [type(o).__name__ for o in scene.objects] == ["Sphere", "Plane"]
    _, world = rt.prepare(scene)
    assert [type(s).__name__ for s in world.shapes] == ["Spheres", "Planes"]
    image = np.asarray(rt.render(None, scene, key))
    assert np.all(image[7:9, 7:9] == 0.0)  # the centre of the view is on the ball
    corner = image[0, 0]
    assert 0.3 < corner.mean() <= 0.5 + 1e-6  # the floor, a little shadowed by the ball
    fresh = rt.render(None, scene, key, renderer="per_ray")  # the readable one asks the same
    np.testing.assert_allclose(np.asarray(fresh), image, atol=1e-6)


# --- the change of frame by declared field kinds --------------------------------------------


def test_to_frame_moves_points_turns_vectors_and_refuses_undeclared_fields():
    @dataclasses.dataclass(frozen=True)
    class Thing:
        at: np.ndarray = frames.point()
        toward: np.ndarray = frames.vector()
        size: np.ndarray = frames.scalar()

    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # rows: the new axes
    origin = np.array([1.0, 2.0, 3.0])
    thing = Thing(np.array([2.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0]), np.array(5.0))
    moved = frames.to_frame(thing, turn, origin)
    np.testing.assert_array_equal(moved.at, [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(moved.toward, [0.0, -1.0, 0.0])
    assert moved.size == 5.0

    Forgot = dataclasses.make_dataclass(
        "Forgot", [("at", np.ndarray, frames.point()), ("aim", np.ndarray)]
    )
    with pytest.raises(TypeError, match=r"Forgot\.aim: declare it frames\.point\(\)"):
        frames.to_frame(Forgot(np.zeros(3), np.zeros(3)), turn, origin)


def test_every_traced_camera_field_declares_its_frame():
    for f in dataclasses.fields(rt.Camera):
        if not f.metadata.get("static"):
            assert frames.frame_of(rt.Camera, f.name) in (frames.POINT, frames.VECTOR)


def test_nearest_hit_ignores_hits_outside_the_interval():
    spheres = rt.sphere.Spheres(jnp.float32([[0, 0, -2], [0, 0, -5]]), jnp.float32([0.5, 0.5]))
    ray = rt.Ray(jnp.float32([0, 0, 0]), jnp.float32([0, 0, -1]))
    rec = hittable.nearest_hit((spheres,), ray, hittable.Interval(0.001, 3.0), -1)
    assert bool(rec.hit) and int(rec.index) == 0 and float(rec.t) == pytest.approx(1.5)
    rec = hittable.nearest_hit((spheres,), ray, hittable.Interval(0.001, 1.0), -1)
    assert not bool(rec.hit) and int(rec.index) == -1 and np.isinf(float(rec.t))
    rec = hittable.nearest_hit((spheres,), ray, hittable.Interval(2.0, 10.0), -1)
    assert int(rec.index) == 0 and float(rec.t) == pytest.approx(2.5)  # inside ball 0
