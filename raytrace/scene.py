"""Scenes on the host: what a scene file says, checked, in float64.

A :class:`Scene` is plain frozen dataclasses of Python floats (the camera settings, the sky and a
tuple of spheres), validated with errors that name the offending key. It is the single source of
truth for the JSON format ``raytrace-scene/1`` (``load_scene``/``save_scene``) and for the book's
scenes (``builtin_scene``). ``world.prepare`` turns one into arrays for the kernel.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .files import write_atomic
from .hittable import SHAPES, shape_kind_of
from .kinds import MATERIALS, kind_of
from .material import Dielectric, Lambertian, Metal
from .sphere import Sphere
from .validate import (
    CHECKS,
    SceneError,
    Vec3,
    camera_problem,
    image_height_for,
    integer,
    json_object,
    number,
    positive,
    radiance,
    vec3,
)

FORMAT = "raytrace-scene/1"
BUILTIN_SCENES = ("lesson_camera", "lesson_wide", "final_cover", "white_furnace")
DEFAULT_SCENE = "lesson_camera"


# --- the data -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GradientSky:
    """The book's sky: ``bottom`` at the horizon blending into ``top`` overhead (``sky.py``)."""

    bottom: Vec3 = (1.0, 1.0, 1.0)
    top: Vec3 = (0.5, 0.7, 1.0)

    def colors(self) -> tuple[Vec3, Vec3]:
        """``(bottom, top)``: what the kernel's sky blends (``sky.Sky``)."""
        return self.bottom, self.top


@dataclasses.dataclass(frozen=True)
class ConstantSky:
    """One colour in every direction (white: the "white furnace")."""

    color: Vec3 = (1.0, 1.0, 1.0)

    def colors(self) -> tuple[Vec3, Vec3]:
        """``(bottom, top)``: a gradient from the colour to itself."""
        return self.color, self.color


Sky = GradientSky | ConstantSky


@dataclasses.dataclass(frozen=True)
class CameraSettings:
    """The book camera's public settings. Give ``aspect_ratio`` or ``image_height`` (or both, if
    they agree); ``image_height`` (the property) is the one the renderer uses."""

    image_width: int = 400
    aspect_ratio: float | None = 16.0 / 9.0
    height: int | None = None
    vfov: float = 90.0
    lookfrom: Vec3 = (0.0, 0.0, 0.0)
    lookat: Vec3 = (0.0, 0.0, -1.0)
    vup: Vec3 = (0.0, 1.0, 0.0)
    defocus_angle: float = 0.0
    focus_dist: float = 10.0
    samples_per_pixel: int = 10
    max_depth: int = 10

    @property
    def image_height(self) -> int:
        if self.height is not None:
            return self.height
        return image_height_for(self.image_width, self.aspect_ratio)


@dataclasses.dataclass(frozen=True)
class Scene:
    """The camera settings, the spheres, the sky, and the primitives of any other shape kind
    (``shapes``; see ``hittable.SHAPES``). ``objects`` is every primitive, in table order."""

    camera: CameraSettings
    spheres: tuple[Sphere, ...]
    sky: Sky = GradientSky()
    shapes: tuple = ()

    @property
    def objects(self) -> tuple:
        """Every primitive, grouped by shape kind in the order of the shape table."""
        groups = group_by_kind(self.spheres + tuple(self.shapes))
        return tuple(o for objects in groups.values() for o in objects)

    def with_objects(self, objects) -> Scene:
        """A copy holding ``objects`` (primitives of any registered shape kind) instead."""
        objects = tuple(objects)
        spheres = tuple(o for o in objects if type(o) is Sphere)
        others = tuple(o for o in objects if type(o) is not Sphere)
        for o in others:
            shape_kind_of(o)  # a clear error for something that is not a shape
        return dataclasses.replace(self, spheres=spheres, shapes=others)

    def with_camera(self, **changes) -> Scene:
        """A copy with some camera settings replaced, validated (``SceneError`` names the key)."""
        allowed = {f.name for f in dataclasses.fields(self.camera)} | {"image_height"}
        for name in changes:
            if name not in allowed:
                raise SceneError(f"camera.{name}: unknown setting{suggest(name, allowed)}")
        if "image_height" in changes:
            changes["height"] = changes.pop("image_height")
            changes.setdefault("aspect_ratio", None)
        elif "image_width" in changes and self.camera.height is not None:
            changes.setdefault("height", None)
            if self.camera.aspect_ratio is None:
                changes["aspect_ratio"] = self.camera.image_width / self.camera.height
        return scene_from_dict(
            scene_to_dict(
                dataclasses.replace(self, camera=dataclasses.replace(self.camera, **changes))
            )
        )


# --- validation -----------------------------------------------------------------------------


def suggest(key: str, allowed) -> str:
    """The end of an "unknown key" message: ``"; did you mean 'x'?"`` for a close name in
    ``allowed``, else the allowed names."""
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else f" (allowed: {', '.join(sorted(allowed))})"


def _check_keys(obj: dict, path: str, required: set[str], optional: set[str]) -> None:
    allowed = required | optional
    for key in obj:
        if key not in allowed:
            raise SceneError(f"{path}{key}: unknown key{suggest(str(key), allowed)}")
    for key in sorted(required):
        if key not in obj:
            raise SceneError(f"{path}{key}: missing required key")


def group_by_kind(objects) -> dict[str, list]:
    """``{shape key: [primitives]}`` in the order of the shape table (every key present)."""
    groups: dict[str, list] = {key: [] for key in SHAPES}
    for o in objects:
        groups[shape_kind_of(o).key].append(o)
    return groups


_CAMERA_KEYS = {
    "image_width",
    "aspect_ratio",
    "image_height",
    "vfov",
    "lookfrom",
    "lookat",
    "vup",
    "defocus_angle",
    "focus_dist",
    "samples_per_pixel",
    "max_depth",
}


def camera_from_dict(obj: Any) -> CameraSettings:
    """The checked settings of a scene file's ``camera`` object (``SceneError`` names the key,
    ``camera.vfov: ...``)."""
    obj = json_object(obj, "camera")
    _check_keys(obj, "camera.", {"image_width"}, _CAMERA_KEYS - {"image_width"})
    width = integer(obj["image_width"], "camera.image_width")
    aspect = height = None
    if "aspect_ratio" in obj:
        aspect = positive(obj["aspect_ratio"], "camera.aspect_ratio")
    if "image_height" in obj:
        height = integer(obj["image_height"], "camera.image_height")
    if aspect is None and height is None:
        raise SceneError("camera.aspect_ratio: missing (give aspect_ratio or image_height)")
    if aspect is not None and height is not None and height != image_height_for(width, aspect):
        raise SceneError(
            f"camera.image_height: {height} disagrees with image_width / aspect_ratio "
            f"(which gives {image_height_for(width, aspect)})"
        )
    d = CameraSettings()
    values = {
        "vfov": number(obj.get("vfov", d.vfov), "camera.vfov"),
        "lookfrom": vec3(obj.get("lookfrom", d.lookfrom), "camera.lookfrom"),
        "lookat": vec3(obj.get("lookat", d.lookat), "camera.lookat"),
        "vup": vec3(obj.get("vup", d.vup), "camera.vup"),
        "defocus_angle": number(obj.get("defocus_angle", d.defocus_angle), "camera.defocus_angle"),
        "focus_dist": number(obj.get("focus_dist", d.focus_dist), "camera.focus_dist"),
    }
    key, problem = camera_problem(**{k: np.asarray(v, np.float64) for k, v in values.items()})
    if key:
        raise SceneError(f"camera.{key}: {problem}, got {_as_list(values[key])}")
    vfov, lookfrom, lookat, vup, defocus_angle, focus_dist = values.values()
    return CameraSettings(
        image_width=width,
        aspect_ratio=aspect,
        height=height,
        vfov=vfov,
        lookfrom=lookfrom,
        lookat=lookat,
        vup=vup,
        defocus_angle=defocus_angle,
        focus_dist=focus_dist,
        samples_per_pixel=integer(
            obj.get("samples_per_pixel", d.samples_per_pixel), "camera.samples_per_pixel"
        ),
        max_depth=integer(obj.get("max_depth", d.max_depth), "camera.max_depth"),
    )


def _fields_from_dict(cls, obj: dict, path: str, skip: tuple[str, ...] = ()) -> dict:
    """The checked values of ``cls``'s fields (each declares a ``check``, see ``validate``)
    from a scene-file object whose keys have been checked."""
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in skip or f.name not in obj:
            continue
        check = f.metadata["check"]
        name = f"{path}.{f.name}"
        values[f.name] = (
            _material_from_dict(obj[f.name], name) if check == "material"
            else CHECKS[check](obj[f.name], name)
        )  # fmt: skip
    return values


def _keys_of(cls, extra: set[str] = frozenset()) -> tuple[set[str], set[str]]:
    """``(required, optional)`` scene-file keys of a host dataclass: fields without a default
    are required."""
    fields = dataclasses.fields(cls)
    required = {f.name for f in fields if f.default is dataclasses.MISSING} | set(extra)
    return required, {f.name for f in fields} - required


def _material_from_dict(obj: Any, path: str):
    obj = json_object(obj, path)
    if "type" not in obj:
        raise SceneError(f"{path}.type: missing required key")
    name = obj["type"]
    if name not in MATERIALS:
        raise SceneError(
            f"{path}.type: unknown material {json.dumps(name)}{suggest(str(name), MATERIALS)}"
        )
    host = MATERIALS[name].host
    required, optional = _keys_of(host, {"type"})
    _check_keys(obj, f"{path}.", required, optional)
    return host(**_fields_from_dict(host, obj, path))


def _shape_from_dict(kind, obj: Any, path: str):
    obj = json_object(obj, path)
    _check_keys(obj, f"{path}.", *_keys_of(kind.host))
    return kind.host(**_fields_from_dict(kind.host, obj, path))


def _sky_from_dict(obj: Any) -> Sky:
    obj = json_object(obj, "sky")
    kind = obj.get("type")
    if kind == "gradient":
        _check_keys(obj, "sky.", {"type"}, {"bottom", "top"})
        d = GradientSky()
        return GradientSky(
            radiance(obj.get("bottom", d.bottom), "sky.bottom"),
            radiance(obj.get("top", d.top), "sky.top"),
        )
    if kind == "constant":
        _check_keys(obj, "sky.", {"type", "color"}, set())
        return ConstantSky(radiance(obj["color"], "sky.color"))
    if kind is None:
        raise SceneError("sky.type: missing required key ('gradient' or 'constant')")
    raise SceneError(
        f"sky.type: unknown sky {json.dumps(kind)}{suggest(str(kind), {'gradient', 'constant'})}"
    )


def scene_from_dict(obj: Any) -> Scene:
    """Check a decoded ``raytrace-scene/1`` document and build the :class:`Scene`."""
    obj = json_object(obj, "scene")
    _check_keys(obj, "", {"camera"}, {"format", "sky"} | set(SHAPES))
    if obj.get("format", FORMAT) != FORMAT:
        raise SceneError(f"format: expected {json.dumps(FORMAT)}, got {json.dumps(obj['format'])}")
    camera = camera_from_dict(obj["camera"])
    sky = _sky_from_dict(obj["sky"]) if "sky" in obj else GradientSky()
    objects = []
    for key, kind in SHAPES.items():
        items = obj.get(key, [])
        if not isinstance(items, list):
            raise SceneError(f"{key}: expected a list, got {json.dumps(items, default=str)}")
        objects += [_shape_from_dict(kind, x, f"{key}[{i}]") for i, x in enumerate(items)]
    if not objects:
        first = next(iter(SHAPES))
        what = "sphere" if len(SHAPES) == 1 else f"shape ({', '.join(SHAPES)})"
        raise SceneError(f"{first}: the scene needs at least one {what}")
    return Scene(camera, (), sky).with_objects(objects)


def _as_list(x):
    """A vector as a JSON list; anything else as it is, for validation to name."""
    return list(x) if isinstance(x, (list, tuple, np.ndarray)) else x


def _fields_to_dict(obj) -> dict:
    """A host dataclass (a material or a shape) as its scene-file object."""
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        out[f.name] = _material_to_dict(value) if f.name == "material" else _as_list(value)
    return out


def _material_to_dict(m) -> dict:
    return {"type": kind_of(m).name, **_fields_to_dict(m)}


def scene_to_dict(scene: Scene) -> dict:
    """The JSON document for ``scene``; ``scene_from_dict`` reads it back to an equal Scene."""
    c = scene.camera
    camera = {"image_width": c.image_width}
    if c.aspect_ratio is not None:
        camera["aspect_ratio"] = c.aspect_ratio
    if c.height is not None:
        camera["image_height"] = c.height
    camera.update(
        vfov=c.vfov,
        lookfrom=_as_list(c.lookfrom),
        lookat=_as_list(c.lookat),
        vup=_as_list(c.vup),
        defocus_angle=c.defocus_angle,
        focus_dist=c.focus_dist,
        samples_per_pixel=c.samples_per_pixel,
        max_depth=c.max_depth,
    )
    if isinstance(scene.sky, ConstantSky):
        sky = {"type": "constant", "color": _as_list(scene.sky.color)}
    else:
        sky = {
            "type": "gradient",
            "bottom": _as_list(scene.sky.bottom),
            "top": _as_list(scene.sky.top),
        }
    doc = {"format": FORMAT, "camera": camera, "sky": sky}
    for key, objects in group_by_kind(scene.spheres + tuple(scene.shapes)).items():
        if objects or key == "spheres":
            doc[key] = [_fields_to_dict(o) for o in objects]
    return doc


# --- files ----------------------------------------------------------------------------------


def read_json_file(path: str | os.PathLike, what: str = "scene"):
    """The decoded JSON of a file; ``SceneError`` naming the file for a missing, unreadable or
    malformed one. NaN and Infinity are read as floats, so that the check of each key names
    the bad one."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: no such {what} file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{path}: cannot read {what} file ({err})") from None
    return _decode(text, str(path))


def _decode(text: str, source: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError(
            f"{source}: malformed JSON at line {err.lineno} column {err.colno}: {err.msg}"
        ) from None


def load_scene(path: str | os.PathLike) -> Scene:
    """Read a scene file; ``SceneError`` for a missing, unreadable or invalid one."""
    return scene_from_dict(read_json_file(path, "scene"))


def scene_from_json(text: str, source: str = "<scene>") -> Scene:
    return scene_from_dict(_decode(text, source))


def save_scene(scene: Scene, path: str | os.PathLike) -> None:
    """Write ``scene`` as JSON, atomically: a reader never sees a half-written file."""
    text = json.dumps(scene_to_dict(scene), indent=1) + "\n"
    write_atomic(Path(path), text.encode("utf-8"))


# --- the book's scenes ----------------------------------------------------------------------


SHIPPED_FILES = ("lesson_camera", "final_cover", "white_furnace")
"""The built-in scenes shipped as scene files, ``raytrace/scenes/<name>.json``: each is the one
source of its scene (``lesson_wide`` is the lesson's file seen through another camera)."""


def _shipped(name: str) -> Scene:
    text = resources.files("raytrace").joinpath("scenes", f"{name}.json").read_text("utf-8")
    return scene_from_json(text, source=name)


def builtin_scene(name: str = DEFAULT_SCENE) -> Scene:
    """One of the book's scenes shipped with raytrace: ``lesson_camera`` (the default),
    ``lesson_wide``, ``final_cover`` or ``white_furnace``."""
    if name not in BUILTIN_SCENES:
        raise SceneError(f"{name}: unknown built-in scene{suggest(name, BUILTIN_SCENES)}")
    return lesson_wide_scene() if name == "lesson_wide" else _shipped(name)


def lesson_camera_scene(**camera) -> Scene:
    """The camera lesson's scene (``raytrace/scenes/lesson_camera.json``): ground, blue ball,
    glass ball with an air bubble, fuzzy metal ball, seen from (3, 3, 2) with ``vfov`` 20.
    Keyword arguments override camera settings."""
    scene = _shipped("lesson_camera")
    return scene.with_camera(**camera) if camera else scene


def lesson_wide_scene(**camera) -> Scene:
    """The same balls from (-2, 2, 1) with ``vfov`` 90."""
    return lesson_camera_scene(vfov=90.0, lookfrom=(-2.0, 2.0, 1.0), **camera)


def white_furnace_scene(albedo: float = 0.5, **camera) -> Scene:
    """One grey Lambertian ball under a constant white sky (``white_furnace.json``, albedo 0.5):
    every pixel on the ball converges to exactly ``albedo`` (each bounce keeps that fraction and
    every path ends in the sky)."""
    scene = _shipped("white_furnace")
    if albedo != 0.5:
        (ball,) = scene.spheres
        scene = dataclasses.replace(
            scene, spheres=(dataclasses.replace(ball, material=Lambertian((albedo,) * 3)),)
        )
    return scene.with_camera(**camera) if camera else scene


def final_cover_scene(seed: int = 0, *, grid: int = 11, **camera) -> Scene:
    """A fresh draw of the book's closing scene (the shipped ``final_cover`` is the book's own
    draw): a grey ground, a grid of small random balls and three big ones. ``grid`` is the
    book's 11: the small balls stand at ``a, b`` in ``range(-grid, grid)``, so a wider grid
    draws ``(2 grid)²`` of them by the same rules (for scenes that grow)."""
    rng = np.random.default_rng(seed)
    spheres = [Sphere((0.0, -1000.0, 0.0), 1000.0, Lambertian((0.5, 0.5, 0.5)))]
    for a in range(-grid, grid):
        for b in range(-grid, grid):
            choose_mat = rng.random()
            center = (a + 0.9 * rng.random(), 0.2, b + 0.9 * rng.random())
            if math.dist(center, (4.0, 0.2, 0.0)) <= 0.9:
                continue
            if choose_mat < 0.8:
                material = Lambertian(tuple(float(x) for x in rng.random(3) * rng.random(3)))
            elif choose_mat < 0.95:
                material = Metal(
                    tuple(float(x) for x in rng.uniform(0.5, 1.0, 3)), float(rng.uniform(0, 0.5))
                )
            else:
                material = Dielectric(1.5)
            spheres.append(Sphere(center, 0.2, material))
    spheres += [
        Sphere((0.0, 1.0, 0.0), 1.0, Dielectric(1.5)),
        Sphere((-4.0, 1.0, 0.0), 1.0, Lambertian((0.4, 0.2, 0.1))),
        Sphere((4.0, 1.0, 0.0), 1.0, Metal((0.7, 0.6, 0.5), 0.0)),
    ]
    settings = CameraSettings(
        image_width=400,
        vfov=20.0,
        lookfrom=(13.0, 2.0, 3.0),
        lookat=(0.0, 0.0, 0.0),
        defocus_angle=0.6,
        focus_dist=10.0,
        max_depth=50,
    )
    scene = Scene(settings, tuple(spheres))
    return scene.with_camera(**camera) if camera else scene


__all__ = [
    "BUILTIN_SCENES",
    "DEFAULT_SCENE",
    "FORMAT",
    "CameraSettings",
    "ConstantSky",
    "Dielectric",
    "GradientSky",
    "Lambertian",
    "Metal",
    "Scene",
    "SceneError",
    "Sphere",
    "builtin_scene",
    "final_cover_scene",
    "lesson_camera_scene",
    "lesson_wide_scene",
    "load_scene",
    "read_json_file",
    "save_scene",
    "scene_from_dict",
    "scene_from_json",
    "scene_to_dict",
    "white_furnace_scene",
    "write_atomic",
]
