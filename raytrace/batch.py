"""Batches: many cameras, or many seeds, rendered in one jitted call, and the frames they make.

``render.render_batch`` traces a stack of cameras (a :class:`Camera` whose leaves have a leading
axis ``B``; one image size) side by side in one wavefront kernel, camera ``b`` drawing from
``fold_in(key, b)``. This module makes such stacks and uses them:

* ``orbit_cameras``: ``n`` views circling the scene's ``lookat`` about the ``vup`` axis ``a``.
  The offset ``lookfrom - lookat = h a + r`` splits into a height ``h`` along ``a`` and a radial
  part ``r``; view ``k`` turns ``r`` by ``theta_k = 2 pi k / n`` (Rodrigues, with ``r`` normal to
  ``a``: ``cos(theta) r + sin(theta) a x r``), so distance and height stay and view 0 is the
  scene's own camera;
* ``cameras_from_json``: a list of camera objects with the scene format's ``camera`` keys;
* ``render_seeds``: one camera under many seeds at once (spp sweeps, noise estimates);
* ``write_frames``: a PNG per frame, an animated GIF and a contact sheet;
* ``loop_render``: the same frames one ``render`` at a time, the baseline a batch is timed against.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .camera import Camera
from .image import save_png, to_uint8
from .render import Progress, RenderStats, render, render_prepared
from .scene import (
    CameraSettings,
    Scene,
    SceneError,
    _camera_from_dict,
    _suggest,
    read_json_file,
    scene_to_dict,
    write_atomic,
)
from .world import camera_from_settings, prepare

# The keys a camera object in a cameras list may set: where it looks from and how it sees, and
# the image size (which must come out the same for every camera of a batch).
VIEW_KEYS = ("lookfrom", "lookat", "vup", "vfov", "defocus_angle", "focus_dist")
SIZE_KEYS = ("image_width", "image_height", "aspect_ratio")


# --- stacks of cameras ------------------------------------------------------------------------


def stack_cameras(cameras: Sequence[Camera]) -> Camera:
    """Cameras of one image size stacked on a new leading axis ``[B, ...]`` (NumPy float64).

    ``defocus`` is static, so a mix of pinhole and defocus cameras is stacked as defocus cameras:
    a pinhole's disk is zero, and its rays are the same either way.
    """
    cameras = list(cameras)
    if not cameras:
        raise ValueError("no cameras to stack")
    sizes = sorted({(c.image_width, c.image_height) for c in cameras})
    if len(sizes) > 1:
        shown = ", ".join(f"{w}x{h}" for w, h in sizes)
        raise ValueError(f"the cameras of a batch share one image size, got {shown}")
    defocus = any(c.defocus for c in cameras)
    cameras = [dataclasses.replace(c, defocus=defocus) for c in cameras]
    return jax.tree.map(lambda *x: np.stack([np.asarray(v, np.float64) for v in x]), *cameras)


def _count(name: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {n!r}")
    return int(n)


def orbit_cameras(settings: CameraSettings, n: int) -> Camera:
    """``n`` cameras ``[n, ...]`` circling ``settings.lookat`` about the ``vup`` axis, each at the
    scene camera's distance from ``lookat`` and height along ``vup``, all looking at ``lookat``;
    camera 0 is ``settings``' own, bit for bit. Computed in float64 (``camera_from_settings``)."""
    n = _count("n", n)
    lookfrom, lookat, vup = (
        np.asarray(x, np.float64) for x in (settings.lookfrom, settings.lookat, settings.vup)
    )
    axis = vup / np.linalg.norm(vup)
    offset = lookfrom - lookat
    radial = offset - np.dot(offset, axis) * axis
    cameras = []
    for k in range(n):
        theta = 2 * math.pi * k / n
        turned = math.cos(theta) * radial + math.sin(theta) * np.cross(axis, radial)
        eye = lookfrom + (turned - radial)  # k = 0: turned == radial, so exactly lookfrom
        view = dataclasses.replace(settings, lookfrom=tuple(float(x) for x in eye))
        cameras.append(camera_from_settings(view))
    return stack_cameras(cameras)


# --- cameras from JSON ------------------------------------------------------------------------


def _read_list(source) -> tuple[list, str]:
    """The decoded list and the prefix its errors carry (the file name, for a file)."""
    if not isinstance(source, (str, os.PathLike)):
        return source, ""
    obj = read_json_file(source, "cameras")
    return obj, f"{Path(source)}: "


def _entry_settings(entry: Any, name: str, base_doc: dict, base: CameraSettings):
    if not isinstance(entry, dict):
        got = json.dumps(entry, default=str)
        raise SceneError(f"{name}: expected a camera object, got {got}")
    allowed = VIEW_KEYS + SIZE_KEYS
    for key in entry:
        if key in ("samples_per_pixel", "max_depth"):
            raise SceneError(f"{name}.{key}: not a per-camera setting (one for the whole batch)")
        if key not in allowed:
            raise SceneError(f"{name}.{key}: unknown key{_suggest(str(key), allowed)}")
    # The image size, changed as Scene.with_camera changes it.
    doc = dict(base_doc)
    if "image_height" in entry and "aspect_ratio" not in entry:
        doc.pop("aspect_ratio", None)
    if "aspect_ratio" in entry and "image_height" not in entry:
        doc.pop("image_height", None)
    width_only = "image_width" in entry and not entry.keys() & {"image_height", "aspect_ratio"}
    if width_only and "image_height" in doc:
        doc.setdefault("aspect_ratio", base.image_width / base.image_height)
        del doc["image_height"]
    doc.update(entry)
    try:  # the scene format's own checks of a camera section
        return _camera_from_dict(doc)
    except SceneError as err:
        raise SceneError(re.sub(r"^camera\b", name, str(err))) from None


def camera_settings_from_json(
    source: str | os.PathLike | Sequence[Any], base: CameraSettings
) -> list[CameraSettings]:
    """The settings of every camera in ``source`` (a JSON file holding a list, or the decoded
    list): ``base`` with each object's keys (``lookfrom``, ``lookat``, ``vup``, ``vfov``,
    ``defocus_angle``, ``focus_dist``; the image size too, the same for all) replaced.
    ``SceneError`` names the entry and key: ``cameras[2].vfov: must be between ...``."""
    obj, prefix = _read_list(source)
    if not isinstance(obj, (list, tuple)):
        got = json.dumps(obj, default=str)[:60]
        raise SceneError(f"{prefix}cameras: expected a list of camera objects, got {got}")
    if not obj:
        raise SceneError(f"{prefix}cameras: the list is empty")
    base_doc = scene_to_dict(Scene(base, ()))["camera"]
    settings = []
    for i, entry in enumerate(obj):
        try:
            settings.append(_entry_settings(entry, f"cameras[{i}]", base_doc, base))
        except SceneError as err:
            raise SceneError(f"{prefix}{err}") from None
        first, this = settings[0], settings[-1]
        if (this.image_width, this.image_height) != (first.image_width, first.image_height):
            key = next((k for k in SIZE_KEYS if k in entry), None)
            where = f"cameras[{i}]" + (f".{key}" if key else "")
            raise SceneError(
                f"{prefix}{where}: image size {this.image_width}x{this.image_height} differs from "
                f"cameras[0]'s {first.image_width}x{first.image_height}; the cameras of a batch "
                "share one image size"
            )
    return settings


def cameras_from_json(source: str | os.PathLike | Sequence[Any], base: CameraSettings) -> Camera:
    """The cameras of ``source`` (see ``camera_settings_from_json``), stacked ``[B, ...]``."""
    return stack_cameras([camera_from_settings(s) for s in camera_settings_from_json(source, base)])


# --- rendering --------------------------------------------------------------------------------


def render_batch_with_stats(
    cameras: Camera,
    scene: Scene,
    key: jax.Array | None,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    keys: jax.Array | None = None,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> tuple[jax.Array, RenderStats]:
    """``render.render_batch`` (``[B, H, W, 3]``), also returning its :class:`RenderStats`.
    Camera ``b`` draws from ``fold_in(key, b)``, or from ``keys[b]`` when ``keys`` is given."""
    spp = scene.camera.samples_per_pixel if samples_per_pixel is None else samples_per_pixel
    depth = scene.camera.max_depth if max_depth is None else max_depth
    kernel_camera, world = prepare(scene, cameras)
    return render_prepared(
        kernel_camera,
        world,
        key,
        spp,
        depth,
        lanes=lanes,
        progress=progress,
        batched=True,
        keys=keys,
    )


def _keys(keys_or_seeds) -> jax.Array:
    if isinstance(keys_or_seeds, jax.Array) and jax.dtypes.issubdtype(
        keys_or_seeds.dtype, jax.dtypes.prng_key
    ):
        if keys_or_seeds.ndim != 1 or keys_or_seeds.shape[0] < 1:
            raise ValueError(f"expected a [B] array of keys, got shape {keys_or_seeds.shape}")
        return keys_or_seeds
    seeds = list(np.asarray(keys_or_seeds).reshape(-1)) if np.ndim(keys_or_seeds) else None
    if not seeds or any(
        isinstance(s, (bool, np.bool_))
        or not isinstance(s, (int, np.integer))
        or not 0 <= s < 2**32
        for s in seeds
    ):
        raise ValueError(
            f"expected a [B] key array or whole-number seeds in [0, 2^32), got {keys_or_seeds!r}"
        )
    return jnp.stack([jax.random.key(int(s)) for s in seeds])


def render_seeds(
    scene: Scene,
    keys_or_seeds: jax.Array | Sequence[int],
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    camera: Camera | None = None,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> jax.Array:
    """One camera (default: the scene's) rendered under ``B`` keys in one jitted call:
    ``[B, H, W, 3]``, image ``b`` equal to ``render(camera, scene, keys[b], ...)``.

    Seeds ``s`` stand for ``jax.random.key(s)``. The images are independent, so their mean is a
    render at ``B`` times the samples and their spread measures the noise.
    """
    keys = _keys(keys_or_seeds)
    camera = camera_from_settings(scene.camera) if camera is None else camera
    cameras = stack_cameras([camera] * keys.shape[0])
    return render_batch_with_stats(
        cameras,
        scene,
        None,
        samples_per_pixel,
        max_depth,
        keys=keys,
        lanes=lanes,
        progress=progress,
    )[0]


def loop_render(
    cameras: Camera,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    lanes: int | None = None,
) -> jax.Array:
    """What ``render_batch(cameras, scene, key, ...)`` renders, one ``render`` call at a time in
    a Python loop (camera ``b`` with ``fold_in(key, b)``): ``[B, H, W, 3]``, the baseline a
    batch is timed against. Frame 0 is the batch's sample for sample; the others are the same
    images up to noise (a batch traces every camera in the first one's frame). The image size is
    the same for every camera, so only the first call compiles."""
    images = []
    for b in range(np.shape(cameras.center)[0]):
        camera = jax.tree.map(lambda x, b=b: x[b], cameras)
        k = jax.random.fold_in(key, b)
        images.append(render(camera, scene, k, samples_per_pixel, max_depth, lanes=lanes))
    return jnp.stack(images)


# --- frames on disk ---------------------------------------------------------------------------


class Frames(NamedTuple):
    """What ``write_frames`` wrote."""

    frames: tuple[Path, ...]  # <name>_000.png, <name>_001.png, ...
    gif: Path  # <name>.gif
    sheet: Path  # <name>_sheet.png


def sheet_grid(n: int) -> tuple[int, int]:
    """``(rows, columns)`` of a contact sheet of ``n`` frames: ``ceil(sqrt(n))`` columns."""
    columns = math.isqrt(n - 1) + 1
    return -(-n // columns), columns


def contact_sheet(images: ArrayLike) -> np.ndarray:
    """Frames ``[B, H, W, 3]`` tiled row by row into one linear image ``[rows H, cols W, 3]``
    (``sheet_grid``); cells past the last frame are black."""
    x = np.asarray(images)
    n, h, w, _ = x.shape
    rows, columns = sheet_grid(n)
    sheet = np.zeros((rows * h, columns * w, 3), x.dtype)
    for k in range(n):
        r, c = divmod(k, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = x[k]
    return sheet


def _gif_bytes(images: np.ndarray, duration_ms: int) -> bytes:
    from PIL import Image  # matplotlib's own dependency

    frames = [Image.fromarray(to_uint8(frame)) for frame in images]
    buffer = io.BytesIO()
    frames[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=duration_ms,
        loop=0,
    )
    return buffer.getvalue()


def write_frames(
    images: ArrayLike, out_dir: str | os.PathLike, name: str, *, duration_ms: int = 100
) -> Frames:
    """Write linear frames ``[B, H, W, 3]`` into ``out_dir`` (created if missing): one
    gamma-corrected PNG per frame (``<name>_000.png``, ...), an animated GIF looping forever
    (``<name>.gif``, ``duration_ms`` per frame) and a contact sheet (``<name>_sheet.png``).

    Every file is written atomically (a temporary file beside it, renamed into place), and if
    one fails the ones already written are removed. Pillow merges consecutive frames that are
    identical into one of twice the duration, so such a GIF holds fewer frames than ``B``.
    """
    x = np.asarray(images)
    if x.ndim != 4 or x.shape[-1] != 3 or x.shape[0] < 1:
        raise ValueError(f"expected frames of shape (B, H, W, 3), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the frames hold {int(np.sum(~np.isfinite(x)))} non-finite values")
    _count("duration_ms", duration_ms)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digits = max(3, len(str(x.shape[0] - 1)))
    frames = tuple(out_dir / f"{name}_{k:0{digits}d}.png" for k in range(x.shape[0]))
    gif, sheet = out_dir / f"{name}.gif", out_dir / f"{name}_sheet.png"
    written: list[Path] = []
    try:
        for frame, path in zip(x, frames, strict=True):
            save_png(frame, path)
            written.append(path)
        write_atomic(gif, _gif_bytes(x, duration_ms))
        written.append(gif)
        save_png(contact_sheet(x), sheet)
        written.append(sheet)
    except BaseException:
        for path in written:
            try:
                path.unlink()
            except OSError:
                pass
        raise
    return Frames(frames, gif, sheet)


__all__ = [
    "SIZE_KEYS",
    "VIEW_KEYS",
    "Frames",
    "camera_settings_from_json",
    "cameras_from_json",
    "contact_sheet",
    "loop_render",
    "orbit_cameras",
    "render_batch_with_stats",
    "render_seeds",
    "sheet_grid",
    "stack_cameras",
    "write_frames",
]
