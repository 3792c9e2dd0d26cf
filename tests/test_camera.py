"""The camera (book 1, v4, ``camera::initialize`` / ``get_ray``) against an independent NumPy
pinhole model, plus input checking and the pytree contract."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_unit
from hypothesis import assume, given
from hypothesis import strategies as st

from raytrace import Camera, camera_basis, get_ray, image_height_for, initialize

# --- NumPy reference ---------------------------------------------------------------------------


def np_basis(lookfrom, lookat, vup):
    w = np_unit(np.subtract(lookfrom, lookat, dtype=np.float64))
    u = np_unit(np.cross(np.asarray(vup, np.float64), w))
    v = np.cross(w, u)
    return u, v, w


def np_project(P, center, basis, vfov, width, height):
    """Pinhole projection of world point P to (fractional) pixel (column, row); pixel centres are
    at whole numbers, row 0 at the top. Independent of focus distance."""
    u, v, w = basis
    d = np.asarray(P, np.float64) - np.asarray(center, np.float64)
    x, y, z = d @ u, d @ v, d @ w
    h = math.tan(math.radians(vfov) / 2)
    viewport_w_at_1 = 2 * h * width / height  # the real image ratio
    pixels_per_unit = width / viewport_w_at_1
    col = width / 2 + (x / -z) * pixels_per_unit - 0.5
    row = height / 2 - (y / -z) * pixels_per_unit - 0.5
    return col, row, z


def cam64(camera):
    return {
        f: np.asarray(getattr(camera, f), np.float64)
        for f in (
            "center",
            "pixel00_loc",
            "pixel_delta_u",
            "pixel_delta_v",
            "u",
            "v",
            "w",
            "defocus_disk_u",
            "defocus_disk_v",
        )
    }


# --- strategies --------------------------------------------------------------------------------

coord = st.floats(-10, 10, allow_nan=False, width=32)
vec3 = st.tuples(coord, coord, coord).map(lambda t: np.asarray(t, np.float32))


def _sin_angle(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.linalg.norm(np.cross(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b))


def _good_frame(lookfrom, lookat, vup, min_sin=1e-2):
    view = np.asarray(lookat, np.float64) - np.asarray(lookfrom, np.float64)
    if np.linalg.norm(view) < 1e-2 or np.linalg.norm(vup) < 1e-2:
        return False
    return _sin_angle(vup, view) > min_sin


# --- camera_basis ------------------------------------------------------------------------------


@given(vec3, vec3, vec3)
def test_camera_basis_is_orthonormal_right_handed_and_follows_vup(lookfrom, lookat, vup):
    assume(_good_frame(lookfrom, lookat, vup))
    u, v, w = (np.asarray(x, np.float64) for x in camera_basis(lookfrom, lookat, vup))
    # orthonormal
    for a in (u, v, w):
        assert abs(np.linalg.norm(a) - 1) < 1e-5
    assert abs(u @ v) < 1e-5 and abs(v @ w) < 1e-5 and abs(w @ u) < 1e-5
    # right-handed: cross(u, v) = w
    np.testing.assert_allclose(np.cross(u, v), w, atol=1e-5)
    # w is parallel (same sense) to lookfrom - lookat
    view_back = np_unit(np.asarray(lookfrom, np.float64) - lookat)
    np.testing.assert_allclose(w, view_back, atol=1e-5)
    # u is perpendicular to vup
    up = np_unit(vup)
    assert abs(u @ up) < 1e-4
    # v lies in the plane of vup and w, on vup's side
    assert abs(np.linalg.det(np.stack([v, up, w]))) < 1e-4
    assert v @ up > 0
    # and agrees with the independent reference
    ru, rv, _rw = np_basis(lookfrom, lookat, vup)
    np.testing.assert_allclose(u, ru, atol=1e-4)
    np.testing.assert_allclose(v, rv, atol=1e-4)


def test_camera_basis_default_view():
    u, v, w = (np.asarray(x) for x in camera_basis((0, 0, 0), (0, 0, -1), (0, 1, 0)))
    np.testing.assert_allclose(u, [1, 0, 0], atol=1e-7)
    np.testing.assert_allclose(v, [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(w, [0, 0, 1], atol=1e-7)


# --- initialize: the pinhole model -------------------------------------------------------------


@st.composite
def camera_settings(draw):
    lookfrom, lookat, vup = draw(vec3), draw(vec3), draw(vec3)
    assume(_good_frame(lookfrom, lookat, vup))
    width = draw(st.integers(1, 400))
    height = draw(st.integers(1, 300))
    return {
        "image_width": width,
        "image_height": height,
        "vfov": draw(st.floats(5, 160)),
        "lookfrom": lookfrom,
        "lookat": lookat,
        "vup": vup,
        "focus_dist": draw(st.floats(0.2, 50)),
    }


@given(camera_settings(), st.data())
def test_ray_through_pixel_centre_projects_back_to_that_pixel(settings, data):
    with jax.enable_x64(True):  # float64, so the comparison can be tight
        cam = cam64(initialize(**settings))
    width, height = settings["image_width"], settings["image_height"]
    i = data.draw(st.integers(0, width - 1))
    j = data.draw(st.integers(0, height - 1))
    s = data.draw(st.floats(0.1, 100))
    through = cam["pixel00_loc"] + i * cam["pixel_delta_u"] + j * cam["pixel_delta_v"]
    P = cam["center"] + s * (through - cam["center"])
    basis = np_basis(settings["lookfrom"], settings["lookat"], settings["vup"])
    col, row, z = np_project(P, settings["lookfrom"], basis, settings["vfov"], width, height)
    assert z < 0  # in front of the camera
    assert abs(col - i) < 1e-6 and abs(row - j) < 1e-6
    # the pixel-centre point itself lies on the focus plane
    assert abs((through - cam["center"]) @ basis[2] + settings["focus_dist"]) < 1e-9 * (
        1 + settings["focus_dist"]
    )


@given(camera_settings(), st.data())
def test_world_point_lies_on_the_ray_through_its_projected_pixel(settings, data):
    """The other direction: a random visible world point, projected by NumPy to a fractional
    pixel (col, row), lies on the library's ray through that same fractional pixel."""
    width, height = settings["image_width"], settings["image_height"]
    basis = np_basis(settings["lookfrom"], settings["lookat"], settings["vup"])
    h = math.tan(math.radians(settings["vfov"]) / 2)
    depth = data.draw(st.floats(0.1, 100))
    fx = data.draw(st.floats(-1, 1))
    fy = data.draw(st.floats(-1, 1))
    u, v, w = basis
    P = settings["lookfrom"] + depth * (-w + fx * h * width / height * u + fy * h * v)
    col, row, _ = np_project(P, settings["lookfrom"], basis, settings["vfov"], width, height)
    with jax.enable_x64(True):
        cam = cam64(initialize(**settings))
    direction = cam["pixel00_loc"] + col * cam["pixel_delta_u"] + row * cam["pixel_delta_v"]
    direction -= cam["center"]
    to_p = P - cam["center"]
    np.testing.assert_allclose(np_unit(direction), np_unit(to_p), atol=1e-9)


@pytest.mark.parametrize(
    "settings",
    [
        {
            "image_width": 400,
            "vfov": 20.0,
            "lookfrom": (3.0, 3.0, 2.0),
            "lookat": (0.0, 0.0, -1.0),
            "focus_dist": 10.0,
        },
        {
            "image_width": 200,
            "aspect_ratio": 1.0,
            "vfov": 90.0,
            "lookfrom": (-2.0, 2.0, 1.0),
            "lookat": (0.0, 0.0, -1.0),
            "vup": (0.2, 1.0, 0.1),
            "focus_dist": 3.4,
        },
    ],
)
def test_pinhole_in_float32(settings):
    """The default float32 camera agrees with the float64 pinhole to a small part of a pixel."""
    cam = cam64(initialize(**settings))
    width = settings["image_width"]
    height = image_height_for(width, settings.get("aspect_ratio", 16 / 9))
    basis = np_basis(settings["lookfrom"], settings["lookat"], settings.get("vup", (0, 1, 0)))
    for i, j in [
        (0, 0),
        (width - 1, 0),
        (0, height - 1),
        (width - 1, height - 1),
        (width // 2, height // 3),
    ]:
        P = cam["pixel00_loc"] + i * cam["pixel_delta_u"] + j * cam["pixel_delta_v"]
        col, row, _ = np_project(P, settings["lookfrom"], basis, settings["vfov"], width, height)
        assert abs(col - i) < 1e-2 and abs(row - j) < 1e-2


def _viewport(cam, width, height):
    return (
        np.linalg.norm(cam["pixel_delta_u"]) * width,
        np.linalg.norm(cam["pixel_delta_v"]) * height,
    )


@pytest.mark.parametrize("focus_dist", [1.0, 3.4, 10.0])
def test_viewport_size_uses_tan_and_focus_distance(focus_dist):
    cam = cam64(initialize(image_width=400, aspect_ratio=16 / 9, vfov=90.0, focus_dist=focus_dist))
    vw, vh = _viewport(cam, 400, 225)
    np.testing.assert_allclose(vh, 2 * math.tan(math.radians(45)) * focus_dist, rtol=1e-6)
    np.testing.assert_allclose(vw, vh * 400 / 225, rtol=1e-6)
    # directions: right along u, down along -v
    np.testing.assert_allclose(np_unit(cam["pixel_delta_u"]), cam["u"], atol=1e-6)
    np.testing.assert_allclose(np_unit(cam["pixel_delta_v"]), -cam["v"], atol=1e-6)
    # pixel00 is half a pixel inside the top-left corner of the viewport on the focus plane
    corner = cam["center"] - focus_dist * cam["w"] - vw / 2 * cam["u"] + vh / 2 * cam["v"]
    np.testing.assert_allclose(
        cam["pixel00_loc"],
        corner + 0.5 * (cam["pixel_delta_u"] + cam["pixel_delta_v"]),
        atol=1e-5 * focus_dist,
    )


def test_vfov_changes_viewport_as_tan_says():
    wide = cam64(initialize(image_width=160, image_height=90, vfov=90.0, focus_dist=2.0))
    narrow = cam64(initialize(image_width=160, image_height=90, vfov=20.0, focus_dist=2.0))
    ratio = np.linalg.norm(wide["pixel_delta_v"]) / np.linalg.norm(narrow["pixel_delta_v"])
    np.testing.assert_allclose(
        ratio, math.tan(math.radians(45)) / math.tan(math.radians(10)), rtol=1e-5
    )
    _, vh = _viewport(narrow, 160, 90)
    np.testing.assert_allclose(vh, 2 * math.tan(math.radians(10)) * 2.0, rtol=1e-6)


@pytest.mark.parametrize("width, expected_height", [(400, 225), (401, 225), (1200, 675), (17, 9)])
def test_viewport_uses_real_image_ratio_so_pixels_are_square(width, expected_height):
    cam_obj = initialize(image_width=width, aspect_ratio=16 / 9, vfov=40.0, focus_dist=1.0)
    assert cam_obj.image_height == expected_height
    cam = cam64(cam_obj)
    vw, vh = _viewport(cam, width, expected_height)
    np.testing.assert_allclose(vw / vh, width / expected_height, rtol=1e-6)
    # square pixels, which the aspect_ratio would break whenever int() truncates
    np.testing.assert_allclose(
        np.linalg.norm(cam["pixel_delta_u"]), np.linalg.norm(cam["pixel_delta_v"]), rtol=1e-6
    )


def test_width_401_really_differs_from_aspect_ratio():
    cam = cam64(initialize(image_width=401, aspect_ratio=16 / 9, vfov=40.0, focus_dist=1.0))
    vw, vh = _viewport(cam, 401, 225)
    assert abs(vw / vh - 16 / 9) > 1e-3  # the test above would notice the wrong ratio


@pytest.mark.parametrize(
    "width, aspect, height",
    [
        (400, 16 / 9, 225),
        (401, 16 / 9, 225),
        (1, 16 / 9, 1),
        (100, 1.0, 100),
        (10, 0.3, 33),
        (7, 2.0, 3),
        (3, 4.0, 1),
        (1920, 16 / 9, 1080),
    ],
)
def test_image_height_for(width, aspect, height):
    assert image_height_for(width, aspect) == height
    assert isinstance(image_height_for(width, aspect), int)


def test_explicit_image_height_wins():
    cam = initialize(image_width=100, image_height=37, aspect_ratio=16 / 9)
    assert (cam.image_width, cam.image_height) == (100, 37)


# --- get_ray -----------------------------------------------------------------------------------


def _rays(camera, key, i, j, n):
    keys = jax.random.split(key, n)
    ray = jax.vmap(get_ray, in_axes=(None, 0, None, None))(camera, keys, i, j)
    return np.asarray(ray.origin, np.float64), np.asarray(ray.direction, np.float64)


def _focus_plane_coords(cam, origin, direction, i, j, focus_dist):
    """Where each ray crosses the focus plane, in pixel units relative to pixel (i, j)'s centre."""
    c, w = cam["center"], cam["w"]
    t = (-focus_dist - (origin - c) @ w) / (direction @ w)
    X = origin + t[:, None] * direction
    centre = cam["pixel00_loc"] + i * cam["pixel_delta_u"] + j * cam["pixel_delta_v"]
    du, dv = cam["pixel_delta_u"], cam["pixel_delta_v"]
    a = (X - centre) @ du / (du @ du)
    b = (X - centre) @ dv / (dv @ dv)
    return a, b


@pytest.mark.parametrize("pixel", [(0, 0), (37, 11), (63, 35)])
def test_get_ray_with_defocus(key, pixel):
    i, j = pixel
    angle, focus_dist = 10.0, 3.4
    settings = {
        "image_width": 64,
        "image_height": 36,
        "vfov": 30.0,
        "lookfrom": (1.0, 2.0, 3.0),
        "lookat": (0.0, 0.5, -1.0),
        "vup": (0.0, 1.0, 0.0),
        "defocus_angle": angle,
        "focus_dist": focus_dist,
    }
    camera = initialize(**settings)
    assert camera.defocus
    cam = cam64(camera)
    origin, direction = _rays(camera, key, i, j, 4000)
    radius = focus_dist * math.tan(math.radians(angle / 2))
    u, v, w = np_basis(settings["lookfrom"], settings["lookat"], settings["vup"])
    rel = origin - np.asarray(settings["lookfrom"])
    # origins: in the u, v plane through the centre, inside the disk, and filling it
    np.testing.assert_allclose(rel @ w, 0, atol=1e-5)
    r = np.linalg.norm(rel, axis=-1)
    assert r.max() <= radius * (1 + 1e-5)
    assert r.max() > 0.95 * radius
    assert abs(np.mean(rel @ u)) < 0.05 * radius and abs(np.mean(rel @ v)) < 0.05 * radius
    # every ray crosses the focus plane inside pixel (i, j)'s square
    a, b = _focus_plane_coords(cam, origin, direction, i, j, focus_dist)
    assert np.all(np.abs(a) <= 0.5 + 1e-3) and np.all(np.abs(b) <= 0.5 + 1e-3)
    assert np.abs(a).max() > 0.45 and np.abs(b).max() > 0.45  # and covers it


def test_get_ray_without_defocus_starts_exactly_at_centre(key):
    lookfrom = (1.5, -2.0, 7.25)
    camera = initialize(
        image_width=32,
        image_height=24,
        vfov=60.0,
        lookfrom=lookfrom,
        lookat=(0.0, 0.0, 0.0),
        focus_dist=5.0,
    )
    assert not camera.defocus
    origin, direction = _rays(camera, key, 5, 17, 2000)
    np.testing.assert_array_equal(origin, np.broadcast_to(np.float32(lookfrom), origin.shape))
    a, b = _focus_plane_coords(cam64(camera), origin, direction, 5, 17, 5.0)
    assert np.all(np.abs(a) <= 0.5 + 1e-3) and np.all(np.abs(b) <= 0.5 + 1e-3)
    assert np.abs(a).max() > 0.45 and np.abs(b).max() > 0.45


def test_get_ray_direction_reaches_the_jittered_pixel_sample(key):
    """Direction = pixel_sample - origin (not normalised): origin + direction is on the focus
    plane, within the pixel."""
    camera = initialize(
        image_width=20, image_height=10, vfov=50.0, focus_dist=2.5, defocus_angle=3.0
    )
    cam = cam64(camera)
    origin, direction = _rays(camera, key, 3, 4, 500)
    end = origin + direction
    np.testing.assert_allclose((end - cam["center"]) @ cam["w"], -2.5, atol=1e-5)


def test_get_ray_differs_between_keys_and_repeats_for_the_same_key():
    camera = initialize(image_width=20, image_height=10, defocus_angle=2.0, focus_dist=3.0)
    r1 = get_ray(camera, jax.random.key(5), 3, 4)
    r2 = get_ray(camera, jax.random.key(5), 3, 4)
    r3 = get_ray(camera, jax.random.key(6), 3, 4)
    np.testing.assert_array_equal(np.asarray(r1.origin), np.asarray(r2.origin))
    np.testing.assert_array_equal(np.asarray(r1.direction), np.asarray(r2.direction))
    assert not np.array_equal(np.asarray(r1.origin), np.asarray(r3.origin))
    assert not np.array_equal(np.asarray(r1.direction), np.asarray(r3.direction))


# --- checking of concrete input ----------------------------------------------------------------

BASE = {
    "image_width": 40,
    "image_height": 30,
    "vfov": 60.0,
    "lookfrom": (0.0, 0.0, 0.0),
    "lookat": (0.0, 0.0, -1.0),
    "vup": (0.0, 1.0, 0.0),
    "defocus_angle": 0.0,
    "focus_dist": 1.0,
}


@pytest.mark.parametrize(
    "name, value",
    [
        ("vfov", 0.0),
        ("vfov", 180.0),
        ("vfov", -5.0),
        ("vfov", float("nan")),
        ("vfov", float("inf")),
        ("image_width", 0),
        ("image_height", 0),
        ("image_width", -3),
        ("focus_dist", 0.0),
        ("focus_dist", -1.0),
        ("focus_dist", float("nan")),
        ("defocus_angle", -1.0),
        ("defocus_angle", float("nan")),
        ("lookfrom", (float("inf"), 0.0, 0.0)),
        ("lookfrom", (0.0, float("nan"), 0.0)),
        ("lookat", (0.0, 0.0, float("-inf"))),
        ("vup", (0.0, 0.0, 0.0)),
        ("vup", (0.0, 0.0, 1.0)),  # parallel to the view direction
        ("vup", (0.0, 0.0, -3.0)),  # anti-parallel
        ("lookat", (0.0, 0.0, 0.0)),  # equals lookfrom
    ],
)
def test_degenerate_camera_raises_value_error_naming_the_value(name, value):
    settings = dict(BASE, **{name: value})
    with pytest.raises(ValueError) as info:
        initialize(**settings)
    message = str(info.value)
    assert name in message
    assert repr(value) in message


def test_lookfrom_equal_to_lookat_names_both():
    with pytest.raises(ValueError, match=r"lookat equals lookfrom") as info:
        initialize(**dict(BASE, lookfrom=(1.0, 2.0, 3.0), lookat=(1.0, 2.0, 3.0)))
    assert repr((1.0, 2.0, 3.0)) in str(info.value)


def test_width_zero_without_height_raises():
    with pytest.raises(ValueError, match="image_width"):
        initialize(image_width=0, aspect_ratio=16 / 9)


def test_valid_edge_values_are_accepted():
    initialize(**dict(BASE, vfov=0.5))
    initialize(**dict(BASE, vfov=179.0))
    initialize(**dict(BASE, defocus_angle=0.0))
    initialize(**dict(BASE, image_width=1, image_height=1))
    initialize(**dict(BASE, vup=(0.0, 1.0, 5.0)))  # tilted vup is fine


def test_under_jit_camera_is_traced_and_not_checked():
    def make(lookfrom, lookat, vfov, focus_dist):
        cam = initialize(
            image_width=8,
            image_height=6,
            lookfrom=lookfrom,
            lookat=lookat,
            vfov=vfov,
            focus_dist=focus_dist,
            defocus_angle=0.0,
        )
        return cam.pixel00_loc

    f = jax.jit(make)
    ok = f(jnp.float32([1, 2, 3]), jnp.float32([0, 0, 0]), jnp.float32(45), jnp.float32(2))
    eager = make((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), 45.0, 2.0)
    np.testing.assert_allclose(np.asarray(ok), np.asarray(eager), rtol=1e-5, atol=1e-6)
    # degenerate traced values do not raise (they cannot be checked while tracing)
    bad = f(jnp.float32([1, 2, 3]), jnp.float32([1, 2, 3]), jnp.float32(0), jnp.float32(-1))
    bad.block_until_ready()


# --- pytree contract ---------------------------------------------------------------------------


def test_camera_is_a_pytree_with_static_image_size():
    camera = initialize(image_width=40, image_height=30, defocus_angle=1.0)
    leaves = jax.tree.leaves(camera)
    assert len(leaves) == 9
    assert all(isinstance(x, jax.Array) and x.shape == (3,) for x in leaves)
    rebuilt = jax.tree.unflatten(jax.tree.structure(camera), leaves)
    assert isinstance(rebuilt, Camera)
    assert (rebuilt.image_width, rebuilt.image_height, rebuilt.defocus) == (40, 30, True)
    doubled = jax.tree.map(lambda x: 2 * x, camera)
    np.testing.assert_allclose(np.asarray(doubled.center), 2 * np.asarray(camera.center))
    assert doubled.image_width == 40


def test_jit_over_camera_compiles_once_for_moved_cameras():
    traces = []

    @jax.jit
    def first_ray(camera, key):
        traces.append(None)
        return get_ray(camera, key, camera.image_width - 1, camera.image_height - 1)

    a = initialize(image_width=40, image_height=30, lookfrom=(0.0, 0.0, 0.0))
    b = initialize(image_width=40, image_height=30, lookfrom=(1.0, 2.0, 3.0), vfov=30.0)
    ra = first_ray(a, jax.random.key(1))
    rb = first_ray(b, jax.random.key(2))
    assert len(traces) == 1
    assert not np.allclose(np.asarray(ra.origin), np.asarray(rb.origin))
    np.testing.assert_array_equal(np.asarray(rb.origin), np.float32([1, 2, 3]))
    # a different image size is a different static shape: it must retrace
    first_ray(initialize(image_width=41, image_height=30), jax.random.key(3))
    assert len(traces) == 2


def test_batched_lookfrom_gives_the_individual_cameras():
    froms = np.float32([[0, 0, 0], [1, 2, 3], [-4, 1, 2]])
    batch = initialize(image_width=16, image_height=9, lookfrom=froms, lookat=(0.0, 0.0, -5.0))
    for n, lf in enumerate(froms):
        one = initialize(image_width=16, image_height=9, lookfrom=lf, lookat=(0.0, 0.0, -5.0))
        for x, y in zip(jax.tree.leaves(batch), jax.tree.leaves(one), strict=True):
            np.testing.assert_allclose(np.asarray(x)[n], np.asarray(y), rtol=1e-6, atol=1e-6)


def test_get_ray_samples_are_uniform_over_the_pixel_and_the_lens(key):
    # The jitter is the book's sample_square: uniform in [-0.5, 0.5)^2 around the pixel centre;
    # the lens point is uniform in the defocus disk. Chi-square, with the helpers of
    # test_sampling (p = 1e-4 thresholds).
    from test_sampling import assert_uniform_2d

    focus_dist, angle = 4.0, 8.0
    camera = initialize(
        image_width=40,
        image_height=30,
        vfov=45.0,
        lookfrom=(0.5, 1.0, 2.0),
        lookat=(0.0, 0.0, -1.0),
        focus_dist=focus_dist,
        defocus_angle=angle,
    )
    cam = cam64(camera)
    origin, direction = _rays(camera, key, 7, 3, 40_000)
    a, b = _focus_plane_coords(cam, origin, direction, 7, 3, focus_dist)
    assert_uniform_2d(a, b, (-0.5, 0.5), (-0.5, 0.5))
    radius = focus_dist * math.tan(math.radians(angle / 2))
    rel = origin - cam["center"]
    x, y = rel @ cam["u"] / radius, rel @ cam["v"] / radius
    # uniform in the disk: r^2 and the angle are uniform
    assert_uniform_2d(
        np.minimum(x**2 + y**2, 1 - 1e-9),
        (np.arctan2(y, x) + np.pi) % (2 * np.pi),
        (0, 1),
        (0, 2 * np.pi),
    )
