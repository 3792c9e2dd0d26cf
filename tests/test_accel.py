"""The clusters (``accel``): the same nearest hit and the same image as brute force, built only
where they pay, and never a recompilation when the camera moves."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import render_prepared
from test_render import _CompileCounter

from raytrace import accel, bench_scaling
from raytrace.camera import get_ray
from raytrace.hittable import Interval
from raytrace.ray import Ray
from raytrace.sampling import random_unit_vector
from raytrace.scene import CameraSettings, Lambertian, Scene, Sphere, builtin_scene
from raytrace.scenes_gen import SCALING_GRIDS, scaling_scenes, two_sizes_scene, wide_cover_scene
from raytrace.sphere import Spheres
from raytrace.wavefront import default_lanes
from raytrace.world import prepare


@pytest.fixture(scope="module")
def cover():
    """The book's cover scene, small, prepared: ``(scene, camera, world)``."""
    scene = builtin_scene("final_cover").with_camera(image_width=32)
    return (scene, *prepare(scene))


@jax.jit
def _nearest(world, rays, leaving):
    def one(ray, lv):
        rec = world.nearest(world.shapes, ray, Interval(), lv, None, world.naive)
        return rec.t, rec.index, rec.normal

    return jax.vmap(one)(rays, leaving)


def _with_groups(world, group, levels=None):
    """``world`` with its clusters rebuilt under ``levels`` levels of boxes (default one),
    ``group`` children to a node (from the very float32 spheres the kernel tests, so the boxes
    are built on those numbers)."""
    shape = world.shapes[0]
    spheres = shape.spheres
    clusters = accel.build(
        np.asarray(spheres.center, np.float64), np.asarray(spheres.radius, np.float64),
        np.asarray(shape.clusters.axes, np.float64), group=group, levels=levels,
    )  # fmt: skip
    return dataclasses.replace(world, shapes=(accel.ClusteredSpheres(spheres, clusters),))


def _boxes_hold_their_spheres(clusters, spheres):
    """Each real sphere lies inside its cluster's box, in the boxes' frame: ``[C W]`` bools."""
    index = np.asarray(clusters.index)
    axes = np.asarray(clusters.axes, np.float64)
    center = np.asarray(spheres.center, np.float64)[np.maximum(index, 0)] @ axes.T
    radius = np.asarray(spheres.radius, np.float64)[np.maximum(index, 0)]
    cluster = np.arange(index.size) // clusters.width
    lo, hi = np.asarray(clusters.lo).T[cluster], np.asarray(clusters.hi).T[cluster]
    inside = np.all(center - radius[:, None] >= lo, axis=1)
    return inside & np.all(center + radius[:, None] <= hi, axis=1)


def _camera_and_bounce_rays(camera, world, key, n):
    """``n`` camera rays and the ``n`` rays they scatter into (leaving the sphere they hit)."""
    k_pixel, k_ray, k_dir = jax.random.split(key, 3)
    pixel = jax.random.randint(k_pixel, (n,), 0, camera.image_width * camera.image_height)
    cam = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, jax.random.split(k_ray, n), pixel % camera.image_width, pixel // camera.image_width
    )
    t, index, normal = _nearest(accel.without_clusters(world), cam, jnp.full(n, -1, jnp.int32))
    hit = index >= 0
    origin = jnp.where(hit[:, None], cam.origin + t[:, None] * cam.direction, cam.origin)
    d = normal + jax.vmap(random_unit_vector)(jax.random.split(k_dir, n))
    direction = jnp.where(hit[:, None], d, cam.direction)
    rays = Ray(jnp.concatenate([cam.origin, origin]), jnp.concatenate([cam.direction, direction]))
    return rays, jnp.concatenate([jnp.full(n, -1, jnp.int32), jnp.where(hit, index, -1)])


def test_only_scenes_with_many_spheres_get_clusters(cover):
    _, _, world = cover
    assert isinstance(world.shapes[0], accel.ClusteredSpheres)
    _, lesson = prepare(builtin_scene("lesson_camera"))  # 5 spheres: brute force, as before
    assert isinstance(lesson.shapes[0], Spheres)
    _, naive = prepare(builtin_scene("final_cover"), naive=True)  # the book's test has none
    assert isinstance(naive.shapes[0], Spheres)


def test_every_small_sphere_is_in_one_box_that_holds_it(cover):
    _, _, world = cover
    clusters, spheres = world.shapes[0].clusters, world.shapes[0].spheres
    index = np.asarray(clusters.index)
    n = spheres.radius.shape[0]
    big = set(np.asarray(clusters.big).tolist())
    assert big == {0}  # the ground, radius 1000, is tested by every ray
    assert sorted(index[index >= 0].tolist()) == sorted(set(range(n)) - big)
    assert np.all(_boxes_hold_their_spheres(clusters, spheres)[index >= 0])


def test_a_second_size_class_goes_into_the_boxes_beyond_max_big(key):
    # 81 spheres are over BIG times the median radius; testing them all would cost every ray
    # more than two cluster visits, so only the MAX_BIG largest stay out of the boxes.
    scene = two_sizes_scene(200, seed=3, image_width=32, max_depth=8)
    radii = np.array([s.radius for s in scene.spheres])
    assert np.sum(radii > accel.BIG * np.median(radii)) == 81
    camera, world = prepare(scene)
    clusters, spheres = world.shapes[0].clusters, world.shapes[0].spheres
    big = np.asarray(clusters.big)
    assert len(big) == accel.MAX_BIG and 0 in big  # the ground first of all
    assert np.all(np.diff(big) > 0) and np.all(radii[big] >= 1.0)
    index = np.asarray(clusters.index)
    assert sorted(index[index >= 0].tolist()) == sorted(set(range(len(radii))) - set(big))
    assert np.all(_boxes_hold_their_spheres(clusters, spheres)[index >= 0])
    rays, leaving = _camera_and_bounce_rays(camera, world, key, 1024)
    t_b, i_b, _ = map(np.asarray, _nearest(accel.without_clusters(world), rays, leaving))
    t_a, i_a, _ = map(np.asarray, _nearest(world, rays, leaving))
    assert np.mean(radii[i_b[i_b >= 0]] == 1.0) > 0.05  # large balls are hit, and found
    np.testing.assert_array_equal(i_a, i_b)
    np.testing.assert_allclose(t_a[i_b >= 0], t_b[i_b >= 0], rtol=4e-7, atol=16 * 1.2e-7)


def test_huge_spheres_stay_out_of_the_boxes_however_many(key):
    # A room walled by 48 spheres of radius 1000 around 150 small balls: each wall's box would
    # cover the scene, so all 49 (the floor too) are tested by every ray, beyond MAX_BIG.
    angles = 2 * np.pi * np.arange(48) / 48
    walls = [Sphere((1015 * np.cos(a), 0.0, 1015 * np.sin(a)), 1000.0, Lambertian((0.6,) * 3))
             for a in angles]  # fmt: skip
    g = np.random.default_rng(0)
    balls = [Sphere((g.uniform(-10, 10), 0.2, g.uniform(-10, 10)), 0.2, Lambertian((0.3,) * 3))
             for _ in range(150)]  # fmt: skip
    floor = Sphere((0.0, -1000.0, 0.0), 1000.0, Lambertian((0.5,) * 3))
    settings = CameraSettings(image_width=32, vfov=60.0, lookfrom=(8.0, 3.0, 8.0),
                              lookat=(0.0, 0.0, 0.0), max_depth=8)  # fmt: skip
    scene = Scene(settings, (*walls, floor, *balls))
    camera, world = prepare(scene)
    clusters = world.shapes[0].clusters
    assert np.asarray(clusters.big).tolist() == list(range(49))
    rays, leaving = _camera_and_bounce_rays(camera, world, key, 512)
    _, i_b, _ = map(np.asarray, _nearest(accel.without_clusters(world), rays, leaving))
    _, i_a, _ = map(np.asarray, _nearest(world, rays, leaving))
    assert 0.2 < np.mean(i_b < 48) < 1.0  # walls and balls both hit
    np.testing.assert_array_equal(i_a, i_b)


def test_two_levels_every_cluster_box_is_in_its_group_box_and_empty_ones_are_never_entered(
    cover, key,
):  # fmt: skip
    _, _, world = cover
    spheres = world.shapes[0].spheres
    clusters = _with_groups(world, 3).shapes[0].clusters  # 16 clusters: 6 groups, the last padded
    assert clusters.group == 3 and clusters.levels == 1 and clusters.top_lo.shape == (3, 6)
    index = np.asarray(clusters.index).reshape(-1, clusters.width)
    n = spheres.radius.shape[0]
    assert sorted(index[index >= 0].tolist()) == list(range(1, n))  # all but the ground
    assert np.all(_boxes_hold_their_spheres(clusters, spheres)[index.ravel() >= 0])
    real = (index >= 0).any(axis=1)
    assert real.sum() == 16 and not real[-2:].any()  # the last group: one cluster, two empty
    # A group's box holds each of its clusters' (padded) boxes, so it holds every hit they do.
    lo, hi = np.asarray(clusters.lo).T, np.asarray(clusters.hi).T
    group = np.arange(lo.shape[0]) // clusters.group
    g_lo, g_hi = np.asarray(clusters.top_lo).T[group], np.asarray(clusters.top_hi).T[group]
    assert np.all((g_lo <= lo)[real]) and np.all((hi <= g_hi)[real])
    # No ray, from anywhere, in any direction, enters an empty cluster's box.
    k_o, k_d = jax.random.split(key)
    rays = Ray(20 * jax.random.normal(k_o, (512, 3)), jax.random.normal(k_d, (512, 3)))
    entry = jax.vmap(lambda r: accel.box_entry(clusters.lo, clusters.hi, r))(rays)
    assert np.all(np.asarray(entry)[:, ~real] == np.inf)
    assert np.any(np.asarray(entry)[:, real] < np.inf)  # the real ones are entered


def test_every_level_holds_the_one_below_and_the_top_holds_every_cluster(cover):
    _, _, world = cover
    # 16 clusters, two to a node: 8 nodes above them, 4 at the top.
    clusters = _with_groups(world, 2, 2).shapes[0].clusters
    assert clusters.levels == 2 and [c.shape for c in clusters.children] == [(4, 6, 2), (8, 6, 2)]
    assert clusters.top_lo.shape == (3, 4)

    def boxes(row):  # [N, 6, S] -> the children's lo and hi, [N S, 3] each
        return (row[:, :3].transpose(0, 2, 1).reshape(-1, 3),
                row[:, 3:].transpose(0, 2, 1).reshape(-1, 3))  # fmt: skip

    lo, hi = np.asarray(clusters.lo).T, np.asarray(clusters.hi).T  # [16, 3] cluster boxes
    top, lowest = (np.asarray(c) for c in clusters.children)
    for a, b in zip(boxes(lowest), (lo, hi), strict=True):  # the lowest nodes' children
        np.testing.assert_array_equal(a, b)
    node_lo, node_hi = boxes(top)  # the 8 middle nodes' boxes
    real = ~np.isnan(lo[:, 0])
    parent = np.arange(16) // 2
    assert np.all((node_lo[parent] <= lo)[real]) and np.all((hi <= node_hi[parent])[real])
    top_lo, top_hi = np.asarray(clusters.top_lo).T, np.asarray(clusters.top_hi).T
    np.testing.assert_array_equal(top_lo, np.nanmin(node_lo.reshape(4, 2, 3), axis=1))
    np.testing.assert_array_equal(top_hi, np.nanmax(node_hi.reshape(4, 2, 3), axis=1))
    assert accel.levels_for(487) == 0 and accel.levels_for(8100) == 1
    assert accel.levels_for(99_857) == 2


def test_the_packed_walk_gives_every_lane_its_own_walk():
    """``walk_batch`` steps only the lanes still walking, packed into fewer: each lane must end
    where its own while_loop ends, whichever lanes shared its packs, and however many there are
    (more than any pack holds, too)."""
    n = 40
    target = jnp.asarray(np.random.default_rng(3).integers(0, 9, n), jnp.int32)
    r = (target, jnp.arange(n, dtype=jnp.float32))

    def more(r, state):
        return state[0] < r[0]

    def step(r, state):
        count, total = state
        return count + 1, total * 1.5 + r[1]

    start = (jnp.zeros(n, jnp.int32), jnp.ones(n, jnp.float32))
    want = jax.vmap(lambda r, s: jax.lax.while_loop(lambda s: more(r, s), lambda s: step(r, s), s))(
        r, start
    )
    for sizes in ((), (3,), (5, 20), (1, 2, 39)):
        got = jax.jit(lambda r, s, sizes=sizes: accel.walk_batch(more, step, r, s, sizes=sizes))(
            r, start
        )
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_group_size_follows_the_sphere_count_alone():
    # One group would hold every cluster of the book's 487 spheres: one level, as before; and
    # so would 1,940 spheres, where one level was still the faster.
    assert accel.clusters_per_group(486) == accel.clusters_per_group(1939) == 0
    assert accel.clusters_per_group(8100) == accel.GROUP
    _, world = prepare(wide_cover_scene(45))  # 8,100 spheres: two levels, groups of GROUP
    clusters = world.shapes[0].clusters
    assert clusters.group == accel.GROUP
    assert clusters.lo.shape[1] == clusters.group * clusters.top_lo.shape[1]
    with pytest.raises(ValueError, match="group must be a whole number >= 0, got -1"):
        accel.build(np.zeros((80, 3)), np.ones(80), group=-1)


@pytest.mark.parametrize("group, levels", [
    (None, None),
    *(pytest.param(g, n, marks=pytest.mark.slow) for g, n in ((3, 1), (16, 1), (2, 2))),
    (2, 3),
])  # fmt: skip
# one level; two (the last group padded); one group; three and four levels, padded (the middle
# three in .ci/slow)
def test_the_same_nearest_hit_as_brute_force(cover, key, group, levels):
    _, camera, world = cover
    rays, leaving = _camera_and_bounce_rays(camera, world, key, 2048)
    if group is not None:
        world = _with_groups(world, group, levels)
        assert world.shapes[0].clusters.levels == levels
    t_b, i_b, n_b = map(np.asarray, _nearest(accel.without_clusters(world), rays, leaving))
    t_a, i_a, n_a = map(np.asarray, _nearest(world, rays, leaving))
    assert 0.5 < np.mean(i_b >= 0) < 1.0  # both hits and misses are checked
    np.testing.assert_array_equal(i_a, i_b)  # the same sphere, every time
    # The same t, up to the rounding of the same float32 test compiled in another context: the
    # roots' error is about eps times the distance to the centre (a few units here).
    np.testing.assert_allclose(t_a[i_b >= 0], t_b[i_b >= 0], rtol=4e-7, atol=16 * 1.2e-7)
    np.testing.assert_allclose(n_a, n_b, atol=1e-5)


def test_the_same_image_as_brute_force(cover, key):
    _, camera, world = cover
    accelerated, _ = render_prepared(camera, world, key, 2, 8)
    brute, _ = render_prepared(camera, accel.without_clusters(world), key, 2, 8)
    diff = np.abs(np.asarray(accelerated) - np.asarray(brute))
    # Float rounding only: most pixels are bit for bit the same, none differs visibly.
    assert np.mean(diff == 0) > 0.9
    assert diff.max() < 0.02 and diff.mean() < 1e-4


def test_the_camera_moves_without_recompiling(cover, key):
    scene, camera, world = cover
    render_prepared(camera, world, key, 1, 4)
    moved = scene.with_camera(lookfrom=(11.0, 3.0, -4.0), vfov=30.0, focus_dist=8.0)
    with _CompileCounter() as later:
        image, _ = render_prepared(*prepare(moved), key, 1, 4)
    assert later.count == 0
    assert np.isfinite(np.asarray(image)).all()


def test_two_levels_move_with_the_camera_without_recompiling(cover, key):
    scene, camera, world = cover
    rays, leaving = _camera_and_bounce_rays(camera, world, key, 2048)  # the kernels above
    _nearest(_with_groups(world, 3), rays, leaving)
    moved = scene.with_camera(lookfrom=(11.0, 3.0, -4.0), vfov=30.0, focus_dist=8.0)
    moved_world = _with_groups(prepare(moved)[1], 3)
    with _CompileCounter() as later:
        _, index, _ = _nearest(moved_world, rays, leaving)
    assert later.count == 0
    # The moved boxes still find what brute force finds from there.
    _, i_b, _ = _nearest(accel.without_clusters(moved_world), rays, leaving)
    np.testing.assert_array_equal(np.asarray(index), np.asarray(i_b))


def test_the_sphere_count_axis_follows_the_book_rules():
    scenes = scaling_scenes(SCALING_GRIDS[:2])
    assert list(scenes) == [40, 487]  # the book's grid, 11, gives its own 487 spheres
    book = builtin_scene("final_cover")
    assert len(book.spheres) == 487
    wide = wide_cover_scene(11, seed=3).camera
    assert (wide.lookfrom, wide.vfov, wide.defocus_angle) == (
        book.camera.lookfrom,
        book.camera.vfov,
        book.camera.defocus_angle,
    )
    with pytest.raises(ValueError, match="grid must be a whole number >= 1, got 0"):
        wide_cover_scene(0)


def test_a_gpu_sized_wavefront_runs_here_and_gives_the_same_image(cover, key):
    _, camera, world = cover
    lanes = default_lanes("gpu")
    assert lanes >= 10**5
    wide, stats = render_prepared(camera, world, key, 1, 3, lanes=lanes)
    narrow, _ = render_prepared(camera, world, key, 1, 3, lanes=default_lanes("cpu"))
    assert stats.samples == camera.image_width * camera.image_height
    # The same samples; only the order in which a pixel's samples are summed may differ.
    np.testing.assert_allclose(np.asarray(wide), np.asarray(narrow), atol=1e-6)


def test_two_levels_render_the_same_image_on_every_device(cover, key):
    # The renderer shards the wavefront over the CPU devices (shard_map): the loop's state must
    # vary with the ray there too. The one-level kernel at these settings was compiled just above.
    _, camera, world = cover
    two, _ = render_prepared(camera, _with_groups(world, 3), key, 1, 3)
    one, _ = render_prepared(camera, world, key, 1, 3)
    diff = np.abs(np.asarray(two) - np.asarray(one))
    assert np.mean(diff == 0) > 0.9 and diff.max() < 0.02  # float rounding only, as above


def test_the_sphere_count_benchmark_puts_brute_force_beside_the_clusters(tmp_path):
    # The cover fixture's image size: the 487-sphere kernels are the ones compiled already.
    config = bench_scaling.ScalingConfig(grids=(3, 11), width=32, spp=1, max_depth=3, repeats=1)
    result = bench_scaling.run(config)
    variants = [(r["spheres"], r["variant"]) for r in result["rows"]]
    # 40 spheres keep brute force alone: the clusters exist only where they pay.
    assert variants == [(40, "brute force"), (487, "brute force"), (487, "clusters")]
    assert all(r["rays"] > 0 and r["rays_per_second"] > 0 for r in result["rows"])
    assert list(result["ratios"]) == ["487 spheres: clusters / brute force rays/s"]
    paths = bench_scaling.write(result, tmp_path)
    assert [p.name for p in paths] == ["scaling.json", "scaling.md", "scaling.png"]
    assert "| 487 | clusters |" in paths[1].read_text()
