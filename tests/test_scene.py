"""Scene files (raytrace-scene/1): the shipped scenes, round trips, and errors that name the key."""

import copy
import json
import math
import os
from importlib import resources

import jax
import numpy as np
import pytest
from helpers import schema_errors

import raytrace as rt
from raytrace.material import Dielectric, Lambertian, Metal
from raytrace.scene import (
    BUILTIN_SCENES,
    SHIPPED_FILES,
    SceneError,
    lesson_camera_scene,
    lesson_wide_scene,
    load_scene,
    save_scene,
    scene_from_dict,
    scene_from_json,
    scene_to_dict,
    white_furnace_scene,
)


def doc():
    return scene_to_dict(rt.builtin_scene("lesson_camera"))


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_builtin_scenes_load_and_round_trip(name, tmp_path):
    scene = rt.builtin_scene(name)
    save_scene(scene, tmp_path / "s.json")
    assert load_scene(tmp_path / "s.json") == scene
    assert not [p for p in tmp_path.iterdir() if p.name != "s.json"]  # no temporary left


SCHEMA = json.loads(resources.files("raytrace").joinpath("scene.schema.json").read_text())


@pytest.mark.parametrize("name", SHIPPED_FILES)
def test_shipped_scene_files_follow_the_schema(name):
    text = resources.files("raytrace").joinpath("scenes", f"{name}.json").read_text()
    assert schema_errors(json.loads(text), SCHEMA) == []


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_what_raytrace_writes_follows_the_schema(name):
    assert schema_errors(scene_to_dict(rt.builtin_scene(name)), SCHEMA) == []


def test_every_shipped_file_is_a_builtin_scene():
    shipped = {p.name for p in resources.files("raytrace").joinpath("scenes").iterdir()}
    assert shipped == {f"{name}.json" for name in SHIPPED_FILES}
    assert set(SHIPPED_FILES) <= set(BUILTIN_SCENES)


@pytest.mark.parametrize(
    "change, where, name",
    [
        (lambda d: d["camera"].update(vfov=180), "$.camera.vfov: ", ""),
        (lambda d: d["camera"].pop("aspect_ratio"), "$.camera: ", ""),
        (lambda d: d["camera"].update(lookfron=[1, 2, 3]), "$.camera: ", "'lookfron'"),
        (lambda d: d["spheres"][0].update(radius=0), "$.spheres[0].radius: ", ""),
        (lambda d: d["spheres"][1]["material"].update(type="glass"), "$.spheres[1].material", ""),
        (lambda d: d["spheres"][1]["material"]["albedo"].append(0.5), "$.spheres[1].material", ""),
        (lambda d: d.update(sky={"type": "constant"}), "$.sky: ", ""),
        (lambda d: d.update(format="raytrace-scene/2"), "$.format: ", ""),
        (lambda d: d["camera"].update(max_depth=2.5), "$.camera.max_depth: ", ""),
    ],
)
def test_the_schema_rejects_what_raytrace_rejects(change, where, name):
    d = doc()
    change(d)
    errors = schema_errors(d, SCHEMA)
    # The error is at the key (or, for a key not allowed, names it).
    assert any(e.startswith(where) and name in e for e in errors), errors
    with pytest.raises(SceneError):
        scene_from_dict(d)


def test_the_lesson_scenes_are_the_book_scene_docs_model_describes():
    # One lesson scene (its file): what docs/model.md says it is, seen through two cameras.
    lesson, wide = lesson_camera_scene(), lesson_wide_scene()
    assert lesson == rt.builtin_scene("lesson_camera")
    assert wide == rt.builtin_scene("lesson_wide")
    ground, blue, glass, bubble, metal = lesson.spheres
    assert (ground.center, ground.radius) == ((0.0, -100.5, -1.0), 100.0)
    assert blue.material == Lambertian((0.1, 0.2, 0.5))
    assert glass.center == bubble.center and (glass.radius, bubble.radius) == (0.5, 0.4)
    assert (glass.material, bubble.material) == (Dielectric(1.5), Dielectric(1.0 / 1.5))
    assert metal.material == Metal((0.8, 0.6, 0.2), 1.0)
    c = lesson.camera
    assert (c.lookfrom, c.lookat, c.vfov) == ((3.0, 3.0, 2.0), (0.0, 0.0, -1.0), 20.0)
    assert wide.spheres == lesson.spheres
    assert (wide.camera.lookfrom, wide.camera.vfov) == ((-2.0, 2.0, 1.0), 90.0)
    assert lesson_camera_scene(image_width=64).camera.image_width == 64


def test_white_furnace_builder_changes_only_the_albedo():
    assert white_furnace_scene() == rt.builtin_scene("white_furnace")
    (ball,) = white_furnace_scene(0.25).spheres
    assert ball.material == Lambertian((0.25, 0.25, 0.25))
    assert white_furnace_scene(0.25).camera == white_furnace_scene().camera


def test_final_cover_has_the_books_structure():
    scene = rt.builtin_scene("final_cover")
    assert len(scene.spheres) == 487
    assert scene.spheres[0].radius == 1000 and scene.spheres[0].center == (0, -1000, 0)
    assert scene.camera.defocus_angle == 0.6 and scene.camera.focus_dist == 10
    fresh = rt.scene.final_cover_scene(seed=3)
    assert 400 < len(fresh.spheres) < 490
    small = [s for s in fresh.spheres if s.radius == 0.2]
    assert all(math.dist(s.center, (4, 0.2, 0)) > 0.9 for s in small)


def test_image_height_alone_and_with_an_agreeing_aspect_ratio():
    d = doc()
    del d["camera"]["aspect_ratio"]
    d["camera"]["image_height"] = 100
    assert scene_from_dict(d).camera.image_height == 100
    d["camera"]["aspect_ratio"] = 4.0
    assert scene_from_dict(d).camera.image_height == 100
    d["camera"]["aspect_ratio"] = 2.0
    with pytest.raises(SceneError, match="camera.image_height"):
        scene_from_dict(d)


def test_defaults_fill_optional_keys():
    scene = scene_from_dict(
        {"camera": {"image_width": 10, "aspect_ratio": 1}, "spheres": doc()["spheres"]}
    )
    c = scene.camera
    assert (c.vfov, c.lookfrom, c.lookat, c.vup) == (90, (0, 0, 0), (0, 0, -1), (0, 1, 0))
    assert (c.defocus_angle, c.focus_dist, c.samples_per_pixel, c.max_depth) == (0, 10, 10, 10)
    assert scene.sky == rt.GradientSky()


def test_metal_fuzz_above_one_is_kept_in_the_file_and_clamped_when_rendered():
    d = doc()
    d["spheres"][4]["material"]["fuzz"] = 3.0
    scene = scene_from_dict(d)
    assert scene.spheres[4].material.fuzz == 3.0
    d["spheres"][4]["material"]["fuzz"] = 1.0
    clamped = scene_from_dict(d)
    small = {"image_width": 8, "samples_per_pixel": 2, "max_depth": 4}
    images = [rt.render(None, s.with_camera(**small), jax.random.key(1)) for s in (scene, clamped)]
    np.testing.assert_array_equal(*images)


def _set(path, value):
    def change(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        if value is DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        return d

    return change


DELETE = object()

BAD = [
    (
        _set(("camera", "lookfron"), [1, 2, 3]),
        "camera.lookfron: unknown key; did you mean 'lookfrom'?",
    ),
    (_set(("camera", "image_width"), "400"), "camera.image_width: expected a whole number"),
    (_set(("camera", "image_width"), 0), "camera.image_width: must be >= 1"),
    (_set(("camera", "image_width"), DELETE), "camera.image_width: missing required key"),
    (_set(("camera", "vfov"), 180), "camera.vfov"),
    (_set(("camera", "vfov"), float("nan")), "camera.vfov: expected a finite number"),
    (_set(("camera", "lookat"), [3, 3, 2]), "camera.lookat: equals lookfrom"),
    (_set(("camera", "vup"), [-3, -3, -3]), "camera.vup"),
    (_set(("camera", "vup"), [0, 1]), "camera.vup: expected 3 numbers"),
    (_set(("camera", "focus_dist"), 0), "camera.focus_dist: must be > 0"),
    (_set(("camera", "defocus_angle"), -1), "camera.defocus_angle"),
    (_set(("camera", "samples_per_pixel"), 2.5), "camera.samples_per_pixel"),
    (_set(("camera", "max_depth"), True), "camera.max_depth: expected a whole number"),
    (
        _set(("sky",), {"type": "gradiant"}),
        "sky.type: unknown sky \"gradiant\"; did you mean 'gradient'?",
    ),
    (_set(("sky",), {"type": "constant", "colour": [1, 1, 1]}), "did you mean 'color'?"),
    (_set(("spheres",), []), "spheres: the scene needs at least one sphere"),
    (_set(("spheres",), {}), "spheres: expected a list"),
    (_set(("spheres", 1, "radius"), 0), "spheres[1].radius: must be > 0"),
    (_set(("spheres", 1, "radius"), -0.5), "spheres[1].radius"),
    (_set(("spheres", 1, "center"), [0, "a", 0]), "spheres[1].center[1]: expected a number"),
    (_set(("spheres", 1, "material", "albedo"), [0.1, 1.2, 0.5]), "spheres[1].material.albedo[1]"),
    (_set(("spheres", 1, "material", "type"), "lambertain"), "did you mean 'lambertian'?"),
    (
        _set(("spheres", 2, "material", "refraction_index"), 0),
        "spheres[2].material.refraction_index",
    ),
    (_set(("spheres", 4, "material", "fuzz"), -0.1), "spheres[4].material.fuzz: must be >= 0"),
    (_set(("spheres", 4, "material", "fuz"), 0.1), "did you mean 'fuzz'?"),
    (_set(("spheres", 0, "radios"), 1), "spheres[0].radios: unknown key; did you mean 'radius'?"),
    (_set(("format",), "raytrace-scene/2"), "format: expected"),
    (_set(("extra",), 1), "extra: unknown key"),
]


@pytest.mark.parametrize("change,message", BAD)
def test_bad_documents_raise_scene_errors_naming_the_key(change, message):
    with pytest.raises(SceneError) as err:
        scene_from_dict(change(copy.deepcopy(doc())))
    assert message in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"camera": ')
    with pytest.raises(SceneError, match="malformed JSON at line 1"):
        load_scene(tmp_path / "bad.json")
    (tmp_path / "nan.json").write_text(json.dumps(doc()).replace('"vfov": 20.0', '"vfov": NaN'))
    with pytest.raises(SceneError, match="camera.vfov"):
        load_scene(tmp_path / "nan.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "bin.json")
    with pytest.raises(SceneError, match="did you mean 'lesson_camera'"):
        rt.builtin_scene("lesson_camra")


def test_with_camera_validates_and_names_the_key():
    scene = rt.builtin_scene("lesson_camera")
    assert scene.with_camera(vfov=40).camera.vfov == 40
    assert scene.with_camera(image_width=100).camera.image_height == 56
    with pytest.raises(SceneError, match="camera.vfov"):
        scene.with_camera(vfov=0)
    with pytest.raises(SceneError, match="camera.lookfrom: expected 3 numbers"):
        scene.with_camera(lookfrom=5)


def test_written_files_get_the_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        save_scene(rt.builtin_scene("white_furnace"), tmp_path / "w.json")
    finally:
        os.umask(old)
    assert (tmp_path / "w.json").stat().st_mode & 0o777 == 0o644


def test_scene_from_json_text():
    assert scene_from_json(json.dumps(doc())) == rt.builtin_scene("lesson_camera")
