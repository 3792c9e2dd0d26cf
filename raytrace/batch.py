"""Batches: many cameras, or many seeds, rendered in one jitted call, and the frames they make.

``render_batch`` traces a stack of cameras (a :class:`Camera` whose leaves have a leading axis
``B``; one image size) side by side in one wavefront kernel, camera ``b`` drawing from
``fold_in(key, b)`` (or its own key), and splits work past ``MAX_SAMPLES`` samples into calls by
itself. This module makes such stacks and uses them:

* ``Orbit`` and ``orbit_cameras``: views circling the scene's ``lookat`` about the ``vup`` axis
  ``a`` (the live camera's sliders turn the same orbit);
* ``cameras_from_json``: a list of camera objects with the scene format's ``camera`` keys;
* ``render_batch(camera, scene, keys=...)``: one camera under many keys or seeds at once (spp
  sweeps, noise estimates);
* ``write_frames``: a PNG per frame, an animated GIF and a contact sheet (each optional), the
  linear frames (``.npy``, OpenEXR with the ``exr`` extra) and a JSON manifest;
  ``run_batch``: ``render_batch`` and ``write_frames`` together (what ``raytrace batch`` does).

The manifest (``<name>.json``, format ``raytrace-batch/1``) lists, per frame, its files, its
camera (the scene format's keys), its samples per pixel, the seed and the key it drew from, and
its share of the render's seconds; ``read_manifest`` reads it back to the same ``Manifest``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .camera import Camera
from .image import save_png, to_uint8
from .scene import (
    CameraSettings,
    Scene,
    SceneError,
    camera_from_dict,
    read_json_file,
    scene_to_dict,
    suggest,
    write_atomic,
)
from .validate import MAX_SAMPLES, is_whole, prng_key, render_counts, whole_at_least
from .wavefront import Progress, RenderStats, trace_prepared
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


def _rotate(v: np.ndarray, axis: np.ndarray, theta: float) -> np.ndarray:
    """``v`` turned by ``theta`` about the unit ``axis`` (Rodrigues):
    ``cos(t) v + sin(t) a x v + (1 - cos(t)) (a . v) a``. Exact at ``theta = 0``."""
    if theta == 0:
        return v
    c, s = math.cos(theta), math.sin(theta)
    return c * v + s * np.cross(axis, v) + (1 - c) * np.dot(axis, v) * axis


class Orbit:
    """Views circling ``lookat`` about the ``vup`` axis ``a``, from a scene camera's settings.

    The offset ``lookfrom - lookat`` is split into a height along ``a`` and a radial part ``r``;
    a view turns the offset by ``orbit`` degrees about ``a``, tilts it by ``elevation`` degrees
    (from the scene's own) about the horizontal ``a x r``, and scales it to ``distance``. The
    scene's own view (orbit 0, its elevation and distance) is its ``lookfrom`` bit for bit. A
    camera looking straight along ``vup`` has no radial part: it is given the horizontal
    direction ``a x x`` (or ``a x z``), so the sliders can still tilt it off the axis.
    """

    def __init__(self, settings: CameraSettings):
        self.lookat = np.asarray(settings.lookat, np.float64)
        self.vup = np.asarray(settings.vup, np.float64)
        self.axis = self.vup / np.linalg.norm(self.vup)
        self.start = np.asarray(settings.lookfrom, np.float64)
        self.offset = self.start - self.lookat
        self.distance = float(np.linalg.norm(self.offset))
        height = float(self.offset @ self.axis)
        radial = self.offset - height * self.axis
        horizontal = float(np.linalg.norm(radial))
        if horizontal < 1e-12 * self.distance:  # looking along vup: any horizontal will do
            radial = np.cross(self.axis, [1.0, 0.0, 0.0])
            if np.linalg.norm(radial) < 1e-6:
                radial = np.cross(self.axis, [0.0, 0.0, 1.0])
        self.radial = radial / np.linalg.norm(radial)
        self.elevation = math.degrees(math.atan2(height, horizontal))

    def lookfrom(self, orbit: float = 0.0, elevation: float | None = None,
                 distance: float | None = None) -> np.ndarray:  # fmt: skip
        """The camera position of a view (degrees; ``None``: the scene's own)."""
        offset = _rotate(self.offset, self.axis, math.radians(orbit))
        if elevation is not None and elevation != self.elevation:
            tilt_axis = np.cross(self.axis, _rotate(self.radial, self.axis, math.radians(orbit)))
            # Tilt up: about a x r, away from the plane; clamp short of the axis itself.
            target = max(-89.999, min(89.999, elevation))
            offset = _rotate(offset, -tilt_axis, math.radians(target - self.elevation))
        if distance is not None and distance != self.distance:
            offset = offset * (distance / self.distance)
        return self.start + (offset - self.offset)  # the scene's own view: exactly its lookfrom


def orbit_settings(settings: CameraSettings, n: int) -> list[CameraSettings]:
    """The settings of ``n`` views circling ``settings.lookat`` about the ``vup`` axis, each at
    the scene camera's distance from ``lookat`` and height along ``vup`` (view ``k`` turned by
    ``360 k / n`` degrees); view 0 is ``settings`` itself."""
    n = whole_at_least("n", n)
    orbit = Orbit(settings)
    return [
        dataclasses.replace(
            settings, lookfrom=tuple(float(x) for x in orbit.lookfrom(360.0 * k / n))
        )
        for k in range(n)
    ]


def orbit_cameras(settings: CameraSettings, n: int) -> Camera:
    """The cameras ``[n, ...]`` of ``orbit_settings``, computed in float64
    (``camera_from_settings``); camera 0 is ``settings``' own, bit for bit."""
    return stack_cameras([camera_from_settings(v) for v in orbit_settings(settings, n)])


# --- cameras from JSON ------------------------------------------------------------------------


def _read_list(source) -> tuple[list, str]:
    """The decoded list and the prefix its errors carry (the file name, for a file). A file
    (or ``"-"``, standard input) holds a JSON list, or JSON Lines: one camera object a line."""
    if not isinstance(source, (str, os.PathLike)):
        return source, ""
    if str(source) == "-":
        return _json_lines(sys.stdin.read(), "<stdin>"), "<stdin>: "
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return read_json_file(source, "cameras"), f"{path}: "  # its errors name the file
    if text.lstrip().startswith("["):
        return read_json_file(source, "cameras"), f"{path}: "
    return _json_lines(text, str(path)), f"{path}: "


def _json_lines(text: str, source: str) -> list:
    """One JSON value per non-blank line (JSON Lines); errors name the line."""
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as err:
            raise SceneError(f"{source}: line {number}: not JSON ({err.msg})") from None
    return out


def _entry_settings(entry: Any, name: str, base_doc: dict, base: CameraSettings):
    if not isinstance(entry, dict):
        got = json.dumps(entry, default=str)
        raise SceneError(f"{name}: expected a camera object, got {got}")
    allowed = VIEW_KEYS + SIZE_KEYS
    for key in entry:
        if key in ("samples_per_pixel", "max_depth"):
            raise SceneError(f"{name}.{key}: not a per-camera setting (one for the whole batch)")
        if key not in allowed:
            raise SceneError(f"{name}.{key}: unknown key{suggest(str(key), allowed)}")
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
        return camera_from_dict(doc)
    except SceneError as err:
        raise SceneError(re.sub(r"^camera\b", name, str(err))) from None


def camera_settings_from_json(
    source: str | os.PathLike | Sequence[Any], base: CameraSettings
) -> list[CameraSettings]:
    """The settings of every camera in ``source`` (a JSON file holding a list, a JSON Lines file
    or stream (``"-"``: standard input) of camera objects, or the decoded list): ``base`` with each object's keys (``lookfrom``, ``lookat``, ``vup``, ``vfov``,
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


def _keys(keys_or_seeds) -> jax.Array:
    """A ``[B]`` key array from one, or from whole-number seeds in ``[0, 2^32)``."""
    if isinstance(keys_or_seeds, jax.Array) and jax.dtypes.issubdtype(
        keys_or_seeds.dtype, jax.dtypes.prng_key
    ):
        if keys_or_seeds.ndim != 1 or keys_or_seeds.shape[0] < 1:
            raise ValueError(f"expected a [B] array of keys, got shape {keys_or_seeds.shape}")
        return keys_or_seeds
    seeds = list(np.asarray(keys_or_seeds).reshape(-1)) if np.ndim(keys_or_seeds) else None
    if not seeds or any(not is_whole(s) or not 0 <= s < 2**32 for s in seeds):
        raise ValueError(
            f"expected a [B] key array or whole-number seeds in [0, 2^32), got {keys_or_seeds!r}"
        )
    return jnp.stack([jax.random.key(int(s)) for s in seeds])


def _single(camera: Camera) -> bool:
    return np.ndim(camera.center) == 1


def render_batch(
    cameras: Camera | None,
    scene: Scene,
    key: jax.Array | None = None,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    keys=None,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | bool | None = None,
    with_stats: bool = False,
    max_samples: int = MAX_SAMPLES,
):
    """One scene through many cameras: the linear frames ``[B, H, W, 3]`` (and, with
    ``with_stats``, the summed :class:`RenderStats`, whose ``frame_seconds`` give each frame's
    share of the seconds).

    ``cameras``: a stack (leading axis ``B``, one image size: ``orbit_cameras``,
    ``cameras_from_json``, ``stack_cameras``), traced in one jitted call; or one camera (None:
    the scene's) with ``keys``, one image per key (what ``render(camera, scene, keys[b])``
    renders: spp sweeps, noise estimates). Camera ``b`` draws from ``fold_in(key, b)``, or from
    ``keys[b]`` (a ``[B]`` key array, or whole-number seeds ``s`` for ``jax.random.key(s)``).

    A call takes fewer than ``max_samples`` samples (``validate.MAX_SAMPLES``); more are split
    into calls by themselves (``plan_chunks``). A group of cameras is traced in its first
    camera's frame of reference (``world.prepare``), and the random bounce directions are
    drawn in that frame, so a frame in a later group has other samples than in one unsplit
    call: those of its group, equally valid. A frame too big for one call is the weighted mean
    of parts, part ``k`` drawing from ``fold_in(key_b, k)``.
    """
    spp, depth = render_counts(scene, samples_per_pixel, max_depth)
    if cameras is None:
        cameras = camera_from_settings(scene.camera)
    if keys is not None:
        keys = _keys(keys)
        if _single(cameras):
            cameras = stack_cameras([cameras] * keys.shape[0])
    elif key is None:
        raise ValueError("render_batch needs a key, or keys (one per camera)")
    elif _single(cameras):
        raise ValueError("render_batch: one camera needs keys (one image per key)")
    n = int(np.shape(cameras.center)[0])
    if keys is None:
        key = prng_key(key)
        keys = jax.vmap(lambda b: jax.random.fold_in(key, b))(jnp.arange(n))
    elif keys.shape[0] != n:
        raise ValueError(f"expected one key per camera ({n}), got {keys.shape[0]} keys")
    width, height = cameras.image_width, cameras.image_height
    images = np.zeros((n, height, width, 3), np.float64)
    seconds = [0.0] * n
    totals = [0.0, 0, 0, 0.0]
    for chunk in plan_chunks(n, width * height, spp, max_samples):
        chunk_keys = keys[np.asarray(chunk.cameras)]
        if chunk.spp != spp:  # a part of a frame split by samples
            chunk_keys = jax.vmap(lambda k, p=chunk.part: jax.random.fold_in(k, p))(chunk_keys)
        group = jax.tree.map(lambda x, c=chunk: np.asarray(x)[np.asarray(c.cameras)], cameras)
        kernel_camera, world = prepare(scene, group)
        out, stats = trace_prepared(
            kernel_camera, world, chunk_keys, chunk.spp, depth, lanes=lanes, progress=progress
        )
        for i, b in enumerate(chunk.cameras):
            images[b] += np.asarray(out[i], np.float64) * (chunk.spp / spp)
            seconds[b] += stats.seconds / len(chunk.cameras)
        totals = [totals[0] + stats.seconds, totals[1] + stats.segments,
                  totals[2] + stats.samples, totals[3] + stats.compile_seconds]  # fmt: skip
    frames = jnp.asarray(images, jnp.float32)
    if not with_stats:
        return frames
    return frames, RenderStats(*totals, frame_seconds=tuple(seconds))


# --- frames on disk ---------------------------------------------------------------------------


class Frames(NamedTuple):
    """What ``write_frames`` wrote (None: not asked for)."""

    frames: tuple[Path, ...]  # <name>_000.png, <name>_001.png, ... (empty without PNGs)
    gif: Path | None  # <name>.gif
    sheet: Path | None  # <name>_sheet.png
    linear: tuple[Path, ...] = ()  # <name>_000.npy, <name>_000.exr, ...
    manifest: Path | None = None  # <name>.json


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


LINEAR_FORMATS = ("npy", "exr")
"""Linear per-frame outputs: ``.npy`` (float32 ``[H, W, 3]``), ``.exr`` (float32 RGB, the
``exr`` extra)."""


def linear_formats(text: str) -> tuple[str, ...]:
    """``"npy,exr"`` as ``("npy", "exr")``; ``ValueError`` names an unknown format, or an EXR
    request without the ``exr`` extra installed."""
    formats = tuple(dict.fromkeys(f.strip() for f in str(text).split(",") if f.strip()))
    if not formats:
        raise ValueError(f"expected one or more of {', '.join(LINEAR_FORMATS)}, got {text!r}")
    for fmt in formats:
        if fmt not in LINEAR_FORMATS:
            raise ValueError(f"unknown format {fmt!r}{suggest(fmt, LINEAR_FORMATS)}")
    if "exr" in formats:
        try:
            import OpenEXR  # noqa: F401
        except ImportError:
            raise ValueError("exr needs the exr extra: pip install 'raytrace[exr]'") from None
    return formats


def save_exr(image: ArrayLike, path: str | os.PathLike) -> None:
    """Write a linear image ``[H, W, 3]`` as float32 RGB OpenEXR (ZIP), atomically."""
    try:
        import OpenEXR
    except ImportError as err:
        raise ImportError("EXR output needs the exr extra: pip install 'raytrace[exr]'") from err
    rgb = np.ascontiguousarray(np.asarray(image, np.float32))
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".exr")
    os.close(fd)
    try:
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": rgb}) as f:
            f.write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _save_npy(image, path: Path) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(image, np.float32))
    write_atomic(path, buffer.getvalue())


def write_frames(
    images: ArrayLike,
    out_dir: str | os.PathLike,
    name: str,
    *,
    duration_ms: int = 100,
    png: bool = True,
    gif: bool = True,
    sheet: bool = True,
    linear: Sequence[str] = (),
    manifest: Manifest | None = None,
) -> Frames:
    """Write linear frames ``[B, H, W, 3]`` into ``out_dir`` (created if missing): one
    gamma-corrected PNG per frame (``<name>_000.png``, ...), an animated GIF looping forever
    (``<name>.gif``, ``duration_ms`` per frame) and a contact sheet (``<name>_sheet.png``), each
    unless turned off; the linear frames in each of ``linear`` (``"npy"``, ``"exr"``:
    ``<name>_000.npy``, ...); and, given a ``manifest`` (``make_manifest``), ``<name>.json``
    naming every file written.

    Every file is written atomically (a temporary file beside it, renamed into place), and if
    one fails the ones already written are removed. Pillow merges consecutive frames that are
    identical into one of twice the duration, so such a GIF holds fewer frames than ``B``.
    """
    x = np.asarray(images)
    if x.ndim != 4 or x.shape[-1] != 3 or x.shape[0] < 1:
        raise ValueError(f"expected frames of shape (B, H, W, 3), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the frames hold {int(np.sum(~np.isfinite(x)))} non-finite values")
    whole_at_least("duration_ms", duration_ms)
    linear = tuple(linear)
    for fmt in linear:
        if fmt not in LINEAR_FORMATS:
            raise ValueError(f"linear: unknown format {fmt!r}{suggest(str(fmt), LINEAR_FORMATS)}")
    if manifest is not None and len(manifest.frames) != x.shape[0]:
        raise ValueError(f"the manifest lists {len(manifest.frames)} frames, not {x.shape[0]}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digits = max(3, len(str(x.shape[0] - 1)))
    stems = [f"{name}_{k:0{digits}d}" for k in range(x.shape[0])]
    frames = tuple(out_dir / f"{stem}.png" for stem in stems) if png else ()
    linear_paths = {fmt: [out_dir / f"{stem}.{fmt}" for stem in stems] for fmt in linear}
    gif_path = out_dir / f"{name}.gif" if gif else None
    sheet_path = out_dir / f"{name}_sheet.png" if sheet else None
    manifest_path = out_dir / f"{name}.json" if manifest is not None else None
    written: list[Path] = []
    try:
        for frame, path in zip(x, frames):
            save_png(frame, path)
            written.append(path)
        for fmt, paths in linear_paths.items():
            for frame, path in zip(x, paths, strict=True):
                (_save_npy if fmt == "npy" else save_exr)(frame, path)
                written.append(path)
        if gif_path is not None:
            write_atomic(gif_path, _gif_bytes(x, duration_ms))
            written.append(gif_path)
        if sheet_path is not None:
            save_png(contact_sheet(x), sheet_path)
            written.append(sheet_path)
        if manifest_path is not None:
            files = Manifest(
                **{
                    **manifest._asdict(),
                    "gif": gif_path.name if gif_path else None,
                    "sheet": sheet_path.name if sheet_path else None,
                    "frames": tuple(
                        record._replace(
                            png=frames[k].name if png else None,
                            linear={fmt: paths[k].name for fmt, paths in linear_paths.items()},
                        )
                        for k, record in enumerate(manifest.frames)
                    ),
                }
            )
            write_manifest(files, manifest_path)
            written.append(manifest_path)
    except BaseException:
        for path in written:
            try:
                path.unlink()
            except OSError:
                pass
        raise
    flat = tuple(p for paths in linear_paths.values() for p in paths)
    return Frames(frames, gif_path, sheet_path, flat, manifest_path)


# --- the manifest -----------------------------------------------------------------------------

MANIFEST_FORMAT = "raytrace-batch/1"


class FrameRecord(NamedTuple):
    """One frame of a manifest: its files (names in the manifest's folder; None or empty where
    not written), its camera (the scene format's keys), samples per pixel, the seed and the key
    it drew from (``fold_in(key(seed), index)``), and its share of the render's seconds."""

    index: int
    camera: dict
    samples_per_pixel: int
    seed: int
    key: str
    seconds: float
    png: str | None = None
    linear: dict | None = None


class Manifest(NamedTuple):
    """``<name>.json``: what a batch rendered and wrote, for a pipeline to read."""

    scene: str
    image_width: int
    image_height: int
    max_depth: int
    frames: tuple[FrameRecord, ...]
    gif: str | None = None
    sheet: str | None = None
    format: str = MANIFEST_FORMAT


def _camera_doc(settings: CameraSettings) -> dict:
    doc = scene_to_dict(Scene(settings, ()))["camera"]
    return {k: doc[k] for k in VIEW_KEYS}


def make_manifest(
    name: str, settings: Sequence[CameraSettings], seed: int, seconds: Sequence[float],
    samples_per_pixel: int, max_depth: int,
) -> Manifest:  # fmt: skip
    """The manifest of frames rendered from ``settings`` with ``jax.random.key(seed)`` (frame
    ``b`` from ``fold_in(key, b)``, as ``render_batch`` draws), each taking ``seconds[b]``."""
    frames = tuple(
        FrameRecord(
            b,
            _camera_doc(s),
            int(samples_per_pixel),
            int(seed),
            f"fold_in(key({int(seed)}), {b})",
            float(t),
        )
        for b, (s, t) in enumerate(zip(settings, seconds, strict=True))
    )
    first = settings[0]
    return Manifest(name, first.image_width, first.image_height, int(max_depth), frames)


def write_manifest(manifest: Manifest, path: str | os.PathLike) -> None:
    """Write ``manifest`` as JSON, atomically."""
    doc = manifest._asdict()
    doc["frames"] = [f._asdict() for f in manifest.frames]
    write_atomic(Path(path), (json.dumps(doc, indent=1) + "\n").encode("utf-8"))


def read_manifest(path: str | os.PathLike) -> Manifest:
    """A manifest written by ``write_manifest`` (or ``raytrace batch --manifest``)."""
    doc = read_json_file(path, "manifest")
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise SceneError(f"{path}: format: expected {MANIFEST_FORMAT!r}, got {got!r}")
    try:
        frames = tuple(FrameRecord(**f) for f in doc["frames"])
        return Manifest(**{**doc, "frames": frames})
    except (KeyError, TypeError) as err:
        raise SceneError(f"{path}: not a batch manifest ({err})") from None


# --- splitting the work into calls the kernel can count --------------------------------------


class Chunk(NamedTuple):
    """One kernel call of ``render_batch``: ``cameras`` (their indices), ``spp`` of the
    frame's samples, and which ``part`` of a frame split by samples it is (0 when not)."""

    cameras: tuple[int, ...]
    spp: int
    part: int = 0


def plan_chunks(n_cameras: int, pixels: int, spp: int, max_samples: int = MAX_SAMPLES):
    """Calls of fewer than ``max_samples`` samples each: groups of whole cameras while a
    camera fits, else each camera alone in parts of fewer samples per pixel."""
    per_camera = pixels * spp
    if per_camera < max_samples:
        group = max(1, (max_samples - 1) // per_camera)
        return [
            Chunk(tuple(range(b, min(b + group, n_cameras))), spp)
            for b in range(0, n_cameras, group)
        ]
    most = max(1, (max_samples - 1) // pixels)
    if pixels >= max_samples:
        raise ValueError(f"one sample per pixel of {pixels} pixels is already too many")
    parts = -(-spp // most)
    sizes = [spp // parts + (k < spp % parts) for k in range(parts)]
    return [Chunk((b,), size, part) for b in range(n_cameras) for part, size in enumerate(sizes)]


def run_batch(
    scene: Scene,
    name: str,
    settings: Sequence[CameraSettings],
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    png: bool = True,
    gif: bool = True,
    sheet: bool = True,
    linear: Sequence[str] = (),
    manifest: bool = True,
    progress=None,
    max_samples: int = MAX_SAMPLES,
) -> tuple[Frames, RenderStats]:
    """``render_batch`` of the cameras in ``settings`` (one image size), frame ``b`` drawing
    from ``fold_in(key(seed), b)``, then ``write_frames`` (with the manifest unless
    ``manifest=False``): what ``raytrace batch`` does."""
    c = scene.camera
    settings = list(settings)
    if not settings:
        raise ValueError("no cameras to render")
    cameras = stack_cameras([camera_from_settings(s) for s in settings])
    images, stats = render_batch(
        cameras, scene, jax.random.key(seed), c.samples_per_pixel, c.max_depth,
        max_samples=max_samples, progress=progress, with_stats=True,
    )  # fmt: skip
    seconds = stats.frame_seconds
    record = (
        make_manifest(name, settings, seed, seconds, c.samples_per_pixel, c.max_depth)
        if manifest
        else None
    )
    frames = write_frames(images, out_dir, name, png=png, gif=gif, sheet=sheet, linear=linear,
                          manifest=record)  # fmt: skip
    return frames, stats


__all__ = [
    "LINEAR_FORMATS",
    "MANIFEST_FORMAT",
    "MAX_SAMPLES",
    "SIZE_KEYS",
    "VIEW_KEYS",
    "Chunk",
    "FrameRecord",
    "Frames",
    "Manifest",
    "Orbit",
    "camera_settings_from_json",
    "cameras_from_json",
    "contact_sheet",
    "linear_formats",
    "make_manifest",
    "orbit_cameras",
    "orbit_settings",
    "plan_chunks",
    "read_manifest",
    "render_batch",
    "run_batch",
    "save_exr",
    "sheet_grid",
    "stack_cameras",
    "write_frames",
    "write_manifest",
]
