"""An acceleration structure for the nearest hit: clusters of spheres behind bounding boxes.

Testing every sphere makes a ray's cost grow with the scene. The book's next volume answers with a
bounding volume hierarchy. Under ``vmap`` on XLA a per-ray traversal loop runs as long as the
wavefront's slowest ray, and every step costs a few kernel launches, so what pays is *few steps
of wide vector work*: a shallow hierarchy, wide at every level (groups of boxes, boxes of
spheres).

* **Built on the host, in float64, in the camera frame** that ``world.prepare`` moves the scene
  into. The small spheres are split at the median of their centres along the widest axis, again
  and again, into clusters of ``WIDTH`` spheres each (the last one padded), and each cluster gets
  the box around its spheres, padded by more than float32 rounding can move a hit. The boxes are
  aligned with the world's axes (the scene is laid out along them; the camera frame is turned).
  The split depends only on the number of spheres, so the arrays' shapes do too: moving the
  camera changes the boxes' values, never the kernel.
* **Big spheres stay out.** A sphere far bigger than the rest (the ground of radius 1000) would
  make every box that held it useless, so such spheres are tested by every ray, as before: the
  ``MAX_BIG`` largest at most, unless they are huge (``HUGE``). More of them than that are a
  second size class of the scene, not a ground, and go into the boxes like the rest.
* **Traversal, per ray, one level** (up to ``MIN_GROUPS * GROUP`` clusters, the book's 487
  spheres included): one vectorised slab test against every box (one fused loop, like the sphere
  test) gives each cluster's entry distance; then, nearest box first, the ray tests that box's
  spheres as one vector (``sphere.sphere_t``, the brute-force test itself) and stops when the
  next box starts beyond the nearest hit. On the cover scene a ray enters about 2 boxes on
  average and a wavefront's slowest ray about 4.
* **Two levels, for more clusters.** One level tests all ``n / 32`` boxes per ray and scans
  them all again for the next one, at every step: 253 boxes at 8,100 spheres, so the box work
  grows with the scene as brute force did, only 32 times slower. So the spheres are first split
  into *groups* of ``GROUP`` whole clusters, and each group into its clusters: a group is a
  subtree of the median split, and its box (the union of its clusters' padded boxes) is tight.
  A ray slab-tests the groups' boxes only; then a single ``while_loop`` whose state is the
  group it is in and the entry distances of that group's ``GROUP`` clusters visits one cluster
  per step, nearest first, and when no cluster left in this group starts before the nearest
  hit, moves on in the same step to the next group in entry order, slab-testing its clusters.
  It stops when neither the group nor any later group starts before the hit. At 8,100 spheres a
  ray tests 16 group boxes, then 16 cluster boxes per group entered, instead of 253 and 253,
  and takes 1.4 steps on average (a wavefront's slowest ray about 5).
  One loop, not a loop over groups around a loop over clusters: under ``vmap`` each loop runs
  as long as its slowest lane, and nested loops would pay that at both levels.
* **Memory laid out for the gathers.** Under ``vmap`` every per-ray read of "cluster ``c``" is
  a gather. A cluster's spheres are packed as one row, ``[4, W]`` (x, y, z, radius), and a
  group's cluster boxes as one ``[6, S]`` row, so each visit reads one contiguous block.

**Chosen by measurement** (``benchmarks/nearest_hit.py``, one CPU device): keeping every box's
entry in the loop's state cost a full pass over it per step; sorting the entries first
(``top_k``, which XLA's CPU backend runs as a full sort) cost more than the whole test; finding
the next box by a scan of the entries, as here, won. A binary BVH walked without a stack takes
about two steps per node visited, dozens per ray, so it was not built. For the second level,
slicing a group's cluster boxes out of ``[3, C]`` rows (three strided gathers) made the step
about 1.5 times slower than the packed ``[G, 6, S]`` rows; the packed spheres gained 5-15% more
at 8,100 spheres (nothing measurable at 487). Groups of 8 and of 16 measured within the noise of each other at
8,100 spheres, and so did clusters of 16 spheres; 16 clusters of 32 were as fast as any. A
two-level step costs more than a one-level one (at the book's 487 spheres, 16 clusters in one
group, about 1.3x per nearest hit), so scenes of up to ``MIN_GROUPS * GROUP`` clusters keep one
level: the book's 487 spheres and the 1,940-sphere scene included (see ``MIN_GROUPS``).

**The same image as brute force, within float rounding.** A ray's nearest hit is the smallest
``t``, ties going to the lowest sphere index, as ``sphere.nearest`` chooses; every sphere whose
``t`` could be that small sits in a cluster's box, inside its group's box, that the ray enters no
later than ``t`` (the padding sees to it, at both levels), and the traversal visits every such
box before it stops. So the sphere found is the same. Its ``t`` is the same float32 formula compiled in another
loop, and XLA may round it differently in the last bit; a path that then takes another branch
(a Fresnel choice on the edge) changes one sample. ``tests/test_accel.py`` bounds both.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .hittable import T_MIN, Interval
from .ray import Ray
from .sphere import Spheres, sphere_t
from .sphere import nearest as brute_nearest
from .validate import whole_at_least

MIN_SPHERES = 64
"""Below this many spheres a scene keeps the brute-force test: nothing to gain (measured)."""

WIDTH = 32
"""Spheres per cluster: one cluster is tested as one vector."""

GROUP = 16
"""Clusters per group, the second level's box, where a scene has enough clusters for one."""

MIN_GROUPS = 6
"""Scenes with more than ``MIN_GROUPS * GROUP`` clusters (about 3,000 spheres) get the second
level. Measured per nearest hit (``benchmarks/nearest_hit.py``, one device): at 1,940 spheres
(61 clusters) one level was about 1.2x faster than two, at 8,100 (253) two were 1.5-2x faster
than one (whole renders: 1.15x and 1.7x); one level's cost grows about linearly in the clusters, two levels' barely, and the
lines cross near 95 clusters."""

BIG = 8.0
"""A sphere with more than ``BIG`` times the median radius is tested by every ray (up to
``MAX_BIG`` of them)."""

MAX_BIG = WIDTH
"""The most spheres every ray tests beside the boxes, huge ones apart (``HUGE``): the
``MAX_BIG`` largest of those ``BIG`` picks; the rest go into clusters. Testing them costs every
ray about what one cluster's visit does. A scene with a second size class (40% of its balls 10
times the others') picked 1,601: every ray tested them all, and it rendered 5-6x slower than with
the cap (``scenes_gen.two_sizes_scene``)."""

HUGE = 0.25
"""A sphere ``BIG`` picks whose radius is over ``HUGE`` times the span of the other spheres'
centres stays out of the boxes, beyond ``MAX_BIG`` too: its box would cover much of the scene,
so nearly every ray would visit its cluster (a room walled by 48 spheres of radius 1000 rendered
1.5x slower with 17 of them in clusters)."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Clusters:
    """The structure, as arrays: ``lo, hi: [3, C]``, the clusters' boxes (a row per axis; NaN
    for an empty cluster, which no ray enters); ``packed: [C, 4, W]``, the spheres in cluster
    order, a cluster to a row (x, y, z, radius, in the camera frame); ``index: [C W]`` int32,
    each one's index in the world's spheres (-1 for padding); ``big: [m]`` int32, the spheres
    every ray tests; ``axes: [3, 3]``, the rotation from the camera frame to the boxes' frame
    (the boxes are aligned with the world's axes, along which scenes tend to be laid out).

    Levels above the clusters (``levels`` of them, static; 0: one level): each node holds
    ``group`` (static, ``S``) nodes of the level below, the lowest ones ``S`` clusters each.
    ``top_lo, top_hi: [3, T]`` are the top nodes' boxes (empty with no levels); ``children``,
    from the top down, one ``[N, 6, S]`` array per level: each node's children's boxes (``lo``
    rows, then ``hi``), so ``C = T S^levels``. ``width`` (static) is ``W``."""

    lo: jax.Array
    hi: jax.Array
    packed: jax.Array
    index: jax.Array
    big: jax.Array
    axes: jax.Array
    top_lo: jax.Array
    top_hi: jax.Array
    children: tuple
    width: int = dataclasses.field(metadata={"static": True})
    group: int = dataclasses.field(default=0, metadata={"static": True})

    @property
    def levels(self) -> int:
        """How many levels of boxes stand above the clusters (static)."""
        return len(self.children)


def _split(centers: np.ndarray, order: np.ndarray, width: int) -> list[np.ndarray]:
    """Median splits of ``order`` (indices into ``centers``) into groups of ``width`` (the last
    may be smaller); the sizes depend on ``len(order)`` alone."""
    if len(order) <= width:
        return [order]
    points = centers[order]
    axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
    n_left = width * ((len(order) + width - 1) // width // 2)  # whole clusters on the left
    ranked = order[np.argsort(points[:, axis], kind="stable")]
    return _split(centers, ranked[:n_left], width) + _split(centers, ranked[n_left:], width)


def big_spheres(radii: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Indices of the spheres every ray tests, ascending: of those with more than ``BIG``
    times the median radius, the ``MAX_BIG`` largest (ties to the lower index), and every huge
    one (``HUGE``; ``centers: [n, 3]``). A rule on radii and distances alone:
    rotation-invariant."""
    radii = np.asarray(radii, np.float64)
    picked = np.flatnonzero(radii > BIG * np.median(radii))
    order = picked[np.argsort(-radii[picked], kind="stable")]
    keep, beyond = order[:MAX_BIG], order[MAX_BIG:]
    if len(beyond):
        # The span of the rest (half the spheres at least): twice the distance from their
        # centroid within which 90% of them lie.
        others = np.setdiff1d(np.arange(len(radii)), picked)
        rest = np.asarray(centers, np.float64).reshape(-1, 3)[others]
        span = 2 * np.percentile(np.linalg.norm(rest - rest.mean(axis=0), axis=1), 90)
        keep = np.concatenate([keep, beyond[radii[beyond] > HUGE * span]])
    return np.sort(keep).astype(np.int32)


def use_clusters(n_spheres: int) -> bool:
    """Whether a scene of ``n_spheres`` gets clusters (static: decided when tracing)."""
    return n_spheres >= MIN_SPHERES


def levels_for(n_spheres: int, width: int = WIDTH, group: int = GROUP) -> int:
    """How many levels of boxes a scene of ``n_spheres`` gets above its clusters: the fewest
    that leave at most ``MIN_GROUPS * group`` boxes at the top (static, from the count alone).
    The book's 487 spheres: none; 8,100: one (groups); 100,000: two."""
    n, levels = -(-n_spheres // width), 0
    while n > MIN_GROUPS * group:
        n, levels = -(-n // group), levels + 1
    return levels


def clusters_per_group(n_spheres: int, width: int = WIDTH) -> int:
    """``GROUP`` where a scene of ``n_spheres`` gets levels above its clusters, else 0: one
    level (static, from the count alone)."""
    return GROUP if levels_for(n_spheres, width) else 0


def _tree(centers: np.ndarray, members: np.ndarray, width: int, group: int, height: int):
    """The clusters of ``members`` in tree order, exactly ``group ** height`` of them: median
    splits into nodes of ``group ** (height - 1)`` clusters, each split in turn, a node's
    missing children padded with empty clusters. A node is a subtree of the split, so its box is
    tight."""
    if height == 0:
        (cluster,) = _split(centers, members, width) or [members]
        return [cluster]
    size = group ** (height - 1)
    out = []
    for node in _split(centers, members, width * size):
        out += _tree(centers, node, width, group, height - 1) if size > 1 else [node]
    empty = np.zeros(0, np.int64)
    return out + [empty] * (group**height - len(out))


def build(
    centers: np.ndarray, radii: np.ndarray, axes=None, *, width: int = WIDTH, group=None,
    levels=None, dtype=jnp.float32,
) -> Clusters:  # fmt: skip
    """Clusters for spheres ``centers: [n, 3]``, ``radii: [n]`` (float64, the camera frame),
    as ``dtype`` arrays; ``axes: [3, 3]`` (default: the camera's) turns a camera-frame vector
    into the frame the boxes are aligned with. ``group``: children per node of the levels above
    the clusters, 0 for none (default: ``clusters_per_group``); ``levels``: how many (default
    ``levels_for``; 1 when ``group`` is given)."""
    axes = np.eye(3) if axes is None else np.asarray(axes, np.float64)
    camera_centers = np.asarray(centers, np.float64).reshape(-1, 3)
    centers = camera_centers @ axes.T
    radii = np.asarray(radii, np.float64)
    big = big_spheres(radii, centers)
    small = np.setdiff1d(np.arange(len(radii)), big).astype(np.int64)
    if group is None:
        group = clusters_per_group(len(small), width)
        levels = levels_for(len(small), width) if levels is None else levels
    group = whole_at_least("group", group, 0)
    levels = (1 if group else 0) if levels is None else whole_at_least("levels", levels, 0)
    if levels and group < 2:
        raise ValueError(f"levels above the clusters need group >= 2, got group {group!r}")
    if not len(small):
        groups = []
    elif levels:
        # Top nodes of group^levels whole clusters, each split down to its clusters (``_tree``).
        groups = []
        for node in _split(centers, small, width * group**levels):
            groups += _tree(centers, node, width, group, levels)
    else:
        groups = _split(centers, small, width)
    n_clusters = len(groups)
    index = np.full((n_clusters, width), -1, np.int32)
    for c, g in enumerate(groups):
        index[c, : len(g)] = g
    safe = np.maximum(index, 0)
    c, r = centers[safe], radii[safe]
    valid = (index >= 0)[..., None]
    real = valid[:, 0, 0]  # the clusters that hold a sphere
    lo = np.where(valid, c - r[..., None], np.inf).min(axis=1)
    hi = np.where(valid, c + r[..., None], -np.inf).max(axis=1)
    # Padding: more than the float32 sphere test's rounding (about eps x the distance from the
    # camera, and the radius), so no hit that test reports lies outside its box.
    eps = float(np.finfo(np.dtype(dtype)).eps)
    with np.errstate(invalid="ignore"):  # the empty clusters' inf - inf: replaced just below
        reach = np.maximum(np.abs(lo), np.abs(hi)).max(axis=1, keepdims=True)
        pad = 64 * eps * (reach + (hi - lo).max(axis=1, keepdims=True)) + 1e-6
        lo, hi = lo - pad, hi + pad
    # An empty cluster's box is NaN: every comparison with it is false, so no ray enters it.
    lo[~real], hi[~real] = np.nan, np.nan
    # A node's box is the union of its children's padded boxes: it holds every hit they do.
    # Each node's children's boxes side by side, [N, 6, S]: one contiguous read per node.
    children = []
    node_lo, node_hi = lo, hi
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-empty node: NaN, as it should
        for _ in range(levels if len(small) else 0):
            children.append(
                np.concatenate([node_lo, node_hi], axis=1).reshape(-1, group, 6).transpose(0, 2, 1)
            )
            node_lo = np.nanmin(node_lo.reshape(-1, group, 3), axis=1)
            node_hi = np.nanmax(node_hi.reshape(-1, group, 3), axis=1)
    if children:
        top_lo, top_hi = node_lo, node_hi
    else:
        top_lo = top_hi = np.zeros((0, 3))
    # The spheres themselves stay the very numbers brute force tests (camera frame, one cast).
    # Packed a cluster to a row, [C, 4, W] (x, y, z, radius): one contiguous read per visit.
    center = np.where(valid, camera_centers[safe], 0.0)
    radius = np.where(index >= 0, r, 0.0)
    packed = np.concatenate([center.transpose(0, 2, 1), radius[:, None, :]], axis=1)
    cast = lambda x: jnp.asarray(x, dtype)
    return Clusters(
        cast(lo.T), cast(hi.T), cast(packed), jnp.asarray(index.reshape(-1)),
        jnp.asarray(big), cast(axes), cast(top_lo.T), cast(top_hi.T),
        tuple(cast(c) for c in reversed(children)), width, group if children else 0,
    )  # fmt: skip


def box_entry(lo: jax.Array, hi: jax.Array, ray: Ray, t_max=jnp.inf) -> jax.Array:
    """``[C]``: where the ray enters each box ``lo, hi: [3, C]`` (the slab test), ``inf`` if it
    misses it or the box lies wholly behind ``T_MIN`` or beyond ``t_max`` (or is NaN: empty).
    Written on coordinate rows, as ``sphere.sphere_t`` is, so that XLA fuses it into one loop
    over the boxes."""
    d = ray.direction
    tiny = jnp.asarray(1e-30, d.dtype)
    inv = 1.0 / jnp.where(jnp.abs(d) < tiny, jnp.where(d < 0, -tiny, tiny), d)
    near = far = None
    for axis in range(3):
        t0 = (lo[axis] - ray.origin[axis]) * inv[axis]
        t1 = (hi[axis] - ray.origin[axis]) * inv[axis]
        n, f = jnp.minimum(t0, t1), jnp.maximum(t0, t1)
        near = n if near is None else jnp.maximum(near, n)
        far = f if far is None else jnp.minimum(far, f)
    hit = (near <= far) & (far >= T_MIN) & (near <= t_max)
    return jnp.where(hit, near, jnp.inf)


def turn(axes: jax.Array, v: jax.Array) -> jax.Array:
    """``axes @ v`` for ``axes: [3, 3]``, ``v: [3]``: a camera-frame vector in the boxes' frame
    (``Clusters.axes``), written out so that it fuses with what uses it."""
    return jnp.stack([axes[r, 0] * v[0] + axes[r, 1] * v[1] + axes[r, 2] * v[2] for r in range(3)])


def _better(t, i, best_t, best_i):
    """Brute force's order: the smaller ``t``, then the lower index."""
    return (t < best_t) | ((t == best_t) & (i < best_i))


_NONE = 2**30  # the index of no sphere: above every real one, so any real one beats it


class _Ray(NamedTuple):
    """What one ray's traversal reads and never changes: the ray, the sphere it leaves and
    whether it goes into it, the ray turned into the boxes' frame, and the entries of the
    top level's boxes (``[C]`` clusters, or ``[G]`` groups)."""

    ray: Ray
    left: jax.Array
    inside: jax.Array | None
    box_ray: Ray
    entry: jax.Array


def _visit(clusters: Clusters, r: _Ray, c, best_t, best_i, t_min, t_max):
    """Test cluster ``c``'s spheres as one vector; keep the better of its hit and the best."""
    w = clusters.width
    index = clusters.index.reshape(-1, w)[c]
    packed = clusters.packed[c]
    group = Spheres(packed[:3].T, packed[3])
    t = sphere_t(group, r.ray, r.left, t_min, inside=r.inside, t_max=t_max, ids=index)
    t = jnp.where(index >= 0, t, jnp.inf)
    t_c = jnp.min(t)
    i_c = jnp.min(jnp.where(t == t_c, index, _NONE))
    better = _better(t_c, i_c, best_t, best_i)
    return jnp.where(better, t_c, best_t), jnp.where(better, i_c, best_i)


def _first_hit(clusters: Clusters, spheres: Spheres, ray: Ray, left, t_min, inside, t_max):
    """The best hit before any box: among the big spheres every ray tests, and the ray's
    :class:`_Ray`."""
    dtype = ray.direction.dtype
    n_big = clusters.big.shape[0]
    if n_big:
        big = Spheres(spheres.center[clusters.big], spheres.radius[clusters.big])
        big_left = jnp.min(jnp.where(clusters.big == left, jnp.arange(n_big), n_big))
        best_t, k = brute_nearest(big, ray, big_left, t_min, inside=inside, t_max=t_max)
        best_i = jnp.where(best_t < jnp.inf, clusters.big[k], _NONE)
    else:
        best_t, best_i = jnp.asarray(jnp.inf, dtype), jnp.int32(_NONE)
    box_ray = Ray(turn(clusters.axes, ray.origin), turn(clusters.axes, ray.direction))
    lo, hi = (clusters.top_lo, clusters.top_hi) if clusters.levels else (clusters.lo, clusters.hi)
    # Not clipped at the big spheres' hit: the walk compares every entry with the best hit
    # anyway (``_ahead``), and clipping here made XLA repeat the big spheres' test for every
    # box (83 operations a box and ray instead of 45 on the cover).
    entry = box_entry(lo, hi, box_ray, t_max)
    return _Ray(ray, jnp.asarray(left, jnp.int32), inside, box_ray, entry), best_t, best_i


def _traversal(clusters: Clusters, t_min, t_max):
    """``(begin, more, step)`` of one ray's walk through the boxes: ``begin(r, best_t,
    best_i) -> state``, ``more(r, state) -> bool``, ``step(r, state) -> state``; the best hit
    is the state's last two entries. One level: box after box in (entry, cluster) order, until
    the next box starts beyond the nearest hit. More levels: one cluster per step, nearest first
    within the lowest node the ray is in; when no cluster left there starts before the nearest
    hit, it moves on (in the same step) to that node's parent's next child, and up, and to the
    next top node in entry order; it stops when no row at any level may still hold the hit.
    One loop, not a loop per level: under ``vmap`` each loop runs as long as its slowest lane,
    and nested loops would pay that at every level."""
    s = clusters.group

    if not s:
        ids = jnp.arange(clusters.lo.shape[1], dtype=jnp.int32)

        def begin(r, best_t, best_i):
            lowest = jnp.asarray(-jnp.inf, r.entry.dtype)
            return (*_successor(r.entry, ids, lowest, jnp.int32(-1)), best_t, best_i)

        def more(r, state):
            e, _, best_t, _ = state
            return _ahead(e, best_t)

        def step(r, state):
            e, c, best_t, best_i = state
            best_t, best_i = _visit(clusters, r, c, best_t, best_i, t_min, t_max)
            return (*_successor(r.entry, ids, e, c), best_t, best_i)

        return begin, more, step

    n_top = clusters.top_lo.shape[1]
    top_ids = jnp.arange(n_top, dtype=jnp.int32)
    slots = jnp.arange(s, dtype=jnp.int32)
    levels = clusters.levels

    def enter(r, level, node, best_t):
        """Where the ray enters each child of ``node`` (a node of ``level``, 0 the top): ``[S]``."""
        boxes = clusters.children[level]
        boxes = boxes[jnp.minimum(node, boxes.shape[0] - 1)]
        return box_entry(boxes[:3], boxes[3:], r.box_ray, jnp.minimum(best_t, t_max))

    def nearest_child(row):
        """The child entered first (the lowest of a tie) and the row without it."""
        k = jnp.min(jnp.where(row == jnp.min(row), slots, s - 1))
        return k, jnp.where(slots == k, jnp.inf, row)

    def descend(r, level, node, best_t):
        """The rows from ``level`` down for ``node``, taking the nearest child each time."""
        nodes, rows = [], []
        for lv in range(level, levels):
            row = enter(r, lv, node, best_t)
            nodes.append(node)
            if lv < levels - 1:
                k, row = nearest_child(row)
                node = node * s + k
            rows.append(row)
        return nodes, rows

    def begin(r, best_t, best_i):
        # Start in the nearest top node (every value in the state derives from the ray, as
        # ``shard_map`` wants of a loop's carry).
        lowest = jnp.asarray(-jnp.inf, r.entry.dtype)
        e_first, t = _successor(r.entry, top_ids, lowest, jnp.int32(-1))
        after = _successor(r.entry, top_ids, e_first, t)
        nodes, rows = descend(r, 0, t, best_t)
        return (*after, tuple(nodes), tuple(rows), best_t, best_i)

    def more(r, state):
        e_next, _, _, rows, best_t, _ = state
        return functools.reduce(
            jnp.logical_or, [_ahead(jnp.min(row), best_t) for row in rows], _ahead(e_next, best_t)
        )

    def step(r, state):
        e_next, t_next, nodes, rows, best_t, best_i = state
        nodes, rows = list(nodes), list(rows)
        # Level l needs a new child when no row below it may still hold the hit; the top needs
        # its next node when no row at all may.
        ahead = [_ahead(jnp.min(row), best_t) for row in rows]
        spent = [~functools.reduce(jnp.logical_or, ahead[lv:]) for lv in range(levels)]
        fresh_nodes, fresh_rows = descend(r, 0, t_next, best_t)
        nodes = [jnp.where(spent[0], a, b) for a, b in zip(fresh_nodes, nodes, strict=True)]
        rows = [jnp.where(spent[0], a, b) for a, b in zip(fresh_rows, rows, strict=True)]
        after = _successor(r.entry, top_ids, e_next, t_next)
        e_next, t_next = (jnp.where(spent[0], a, b) for a, b in zip(after, (e_next, t_next)))
        for lv in range(levels - 1):  # a new child at the deepest row not yet spent
            refill = spent[lv + 1] & ~spent[lv]
            k, taken = nearest_child(rows[lv])
            sub_nodes, sub_rows = descend(r, lv + 1, nodes[lv] * s + k, best_t)
            rows[lv] = jnp.where(refill, taken, rows[lv])
            for j, (a, b) in enumerate(zip(sub_nodes, sub_rows, strict=True)):
                nodes[lv + 1 + j] = jnp.where(refill, a, nodes[lv + 1 + j])
                rows[lv + 1 + j] = jnp.where(refill, b, rows[lv + 1 + j])
        # Visit the nearest cluster of the lowest row (one that turns out to start beyond the
        # hit changes nothing).
        k, rows[-1] = nearest_child(rows[-1])
        best_t, best_i = _visit(clusters, r, nodes[-1] * s + k, best_t, best_i, t_min, t_max)
        return e_next, t_next, tuple(nodes), tuple(rows), best_t, best_i

    return begin, more, step


def nearest(
    clusters: Clusters, spheres: Spheres, ray: Ray, left, t_min=T_MIN, *, inside=None,
    t_max=jnp.inf,
):  # fmt: skip
    """``(t, index)`` of the nearest sphere along one ray with ``t_min < t < t_max``, as
    ``sphere.nearest`` finds it (``inf`` and any index on a miss).

    Under ``vmap`` (every renderer) the walk keeps its lanes busy: see ``walk_batch``."""
    left = jnp.asarray(left, jnp.int32)
    if not all(isinstance(x, (int, float)) for x in (t_min, t_max)):  # traced bounds
        return _walk_one(clusters, spheres, ray, left, inside, t_min, t_max)
    return _nearest(float(t_min), float(t_max), inside is None)(
        clusters, spheres, ray, left, inside
    )


def _walk_one(clusters, spheres, ray, left, inside, t_min, t_max):
    r, best_t, best_i = _first_hit(clusters, spheres, ray, left, t_min, inside, t_max)
    begin, more, step = _traversal(clusters, t_min, t_max)
    state = jax.lax.while_loop(
        lambda st: more(r, st), lambda st: step(r, st), begin(r, best_t, best_i)
    )
    return _finish(*state[-2:])


def _finish(best_t, best_i):
    return best_t, jnp.where(best_t < jnp.inf, best_i, 0).astype(jnp.int32)


@functools.cache
def _nearest(t_min, t_max, no_inside: bool):
    """``nearest`` for these static bounds, with its batching rule (``walk_batch``)."""

    def one(clusters, spheres, ray, left, inside):
        inside = None if no_inside else inside
        return _walk_one(clusters, spheres, ray, left, inside, t_min, t_max)

    batched = jax.custom_batching.custom_vmap(one)

    @batched.def_vmap
    def rule(axis_size, in_batched, clusters, spheres, ray, left, inside):
        c_batched, s_batched = (any(jax.tree.leaves(b)) for b in in_batched[:2])
        if c_batched or s_batched:  # a batch of structures: no shared boxes to walk
            out = jax.vmap(one, in_axes=_axes(in_batched))(clusters, spheres, ray, left, inside)
            return out, (True, True)

        def spread(x, b):
            return x if b else jnp.broadcast_to(x, (axis_size, *jnp.shape(x)))

        ray, left, inside = jax.tree.map(spread, (ray, left, inside), tuple(in_batched[2:]))
        inside = None if no_inside else inside
        first = jax.vmap(
            lambda ray, left, inside: _first_hit(
                clusters, spheres, ray, left, t_min, inside, t_max
            )
        )
        r, best_t, best_i = first(ray, left, inside)
        begin, more, step = _traversal(clusters, t_min, t_max)
        state = jax.vmap(begin)(r, best_t, best_i)
        state = walk_batch(more, step, r, state, sizes=_walk_sizes(axis_size))
        return jax.vmap(_finish)(*state[-2:]), (True, True)

    return batched


def _axes(in_batched):
    return jax.tree.map(lambda b: 0 if b else None, in_batched)


WALK_SHARES = (1 / 4,)
"""The packed sizes ``walk_batch`` may run a step at, as shares of the lanes (and all of them).
On the cover a ray visits 1.25 clusters on average but a wavefront's slowest about 4: after
the first step about a third of the lanes still walk, after the second about one in twenty.
Measured in whole renders (cover, 16 spp; 8,100 spheres, 4 spp): one packed size of a quarter
renders as fast as two (1/8 and 1/2) and compiles 13-20% faster, each size being another copy
of the step in the kernel."""


def _walk_sizes(lanes: int) -> tuple[int, ...]:
    return tuple(sorted({max(1, round(lanes * share)) for share in WALK_SHARES} - {lanes}))


def walk_batch(more, step, r, state, *, sizes=()):
    """``vmap(while_loop)`` of one ray's walk over a batch of rays (leading axis ``L``) that
    keeps its lanes busy: each iteration runs ``step`` on the rays still walking only, packed
    in lane order into the smallest of ``sizes`` (ascending, below ``L``) that holds them, or
    on every lane when none does. A plain ``vmap`` of a ``while_loop`` steps every lane as long
    as its slowest one walks; here the work follows the rays that walk. The result is the same
    per ray: a ray's steps, and their order, do not depend on how the lanes are packed."""
    n = jax.tree.leaves(state)[0].shape[0]
    lane = jnp.arange(n, dtype=jnp.int32)

    def going(state):
        return jax.vmap(more)(r, state)

    def full(active, rank, state):
        new = jax.vmap(step)(r, state)
        return jax.tree.map(lambda a, b: jnp.where(_rows(active, a), a, b), new, state)

    def packed(size):
        def run(active, rank, state):
            # The lane of rank k among the walking ones, for k < size (the rest: lane 0).
            which = jnp.zeros(size, jnp.int32).at[jnp.where(active, rank, size)].set(
                lane, mode="drop"
            )
            sub = jax.vmap(step)(*jax.tree.map(lambda x: x[which], (r, state)))
            back = jnp.clip(rank, 0, size - 1)
            return jax.tree.map(
                lambda a, b: jnp.where(_rows(active, b), a[back], b), sub, state
            )

        return run

    branches = [packed(size) for size in sizes] + [full]

    def body(state):
        active = going(state)
        rank = jnp.cumsum(active, dtype=jnp.int32) - 1
        count = rank[-1] + 1
        which = jnp.sum(count > jnp.asarray(sizes, jnp.int32), dtype=jnp.int32)
        return jax.lax.switch(which, branches, active, rank, state)

    return jax.lax.while_loop(lambda state: jnp.any(going(state)), body, state)


def _rows(mask, x):
    return mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))


def _ahead(e, best_t):
    """Whether a box entered at ``e`` may still hold a hit nearer than ``best_t``."""
    return (e < jnp.inf) & (e <= best_t)


def _successor(entry, ids, e, c):
    """The box after box ``c`` (entered at ``e``) in (entry, index) order: ``(entry, index)``,
    ``(inf, n)`` after the last. A scan of ``entry`` that reads it and writes nothing."""
    later = (entry > e) | ((entry == e) & (ids > c))
    e_next = jnp.min(jnp.where(later, entry, jnp.inf))
    c_next = jnp.min(jnp.where(later & (entry == e_next), ids, ids.shape[0]))
    return e_next, c_next


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ClusteredSpheres:
    """Spheres with their clusters: a :class:`~raytrace.hittable.Shape` that answers the same
    as ``spheres`` (the hit, its normal and side), found through ``clusters``."""

    spheres: Spheres
    clusters: Clusters

    def nearest(self, ray: Ray, interval: Interval, leaving, inside, naive: bool):
        if naive:  # the book's test has no clusters: it is there to show float32's traps
            return self.spheres.nearest(ray, interval, leaving, inside, naive)
        return nearest(
            self.clusters, self.spheres, ray, leaving, interval.t_min, inside=inside,
            t_max=interval.t_max,
        )  # fmt: skip

    def surface(self, ray: Ray, t, p, index, leaving, interval: Interval, naive: bool):
        return self.spheres.surface(ray, t, p, index, leaving, interval, naive)


def without_clusters(world):
    """``world`` with every clustered shape back to its plain arrays: the brute-force kernel
    (to compare with, or to measure against)."""
    shapes = tuple(s.spheres if isinstance(s, ClusteredSpheres) else s for s in world.shapes)
    return dataclasses.replace(world, shapes=shapes)


def accelerate(shape, rotation: np.ndarray, cast, *, naive: bool = False):
    """The kernel's arrays for one shape kind (``shape``: float64 NumPy, in the camera frame
    whose axes are the rows of ``rotation``): spheres enough for clusters to pay get them, every
    other shape is only ``cast``. Static structure: a scene of a few spheres keeps the
    brute-force test and its kernel, exactly as before."""
    casted = jax.tree.map(cast, shape)
    if naive or not isinstance(shape, Spheres) or not use_clusters(shape.radius.shape[0]):
        return casted
    dtype = jnp.result_type(casted.radius)
    clusters = build(shape.center, shape.radius, np.asarray(rotation).T, dtype=dtype)
    return ClusteredSpheres(casted, clusters)


__all__ = [
    "BIG",
    "GROUP",
    "HUGE",
    "MAX_BIG",
    "MIN_GROUPS",
    "MIN_SPHERES",
    "WIDTH",
    "ClusteredSpheres",
    "Clusters",
    "accelerate",
    "big_spheres",
    "box_entry",
    "build",
    "clusters_per_group",
    "levels_for",
    "nearest",
    "turn",
    "use_clusters",
    "walk_batch",
    "without_clusters",
]
