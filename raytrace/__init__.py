"""raytrace: "Ray Tracing in One Weekend" (book 1, v4) as pure JAX functions.

Importing raytrace changes no JAX setting. To render on every CPU core, call
``raytrace.use_all_cpu_cores()`` before anything runs on JAX (the command line does).
"""

from ._devices import use_all_cpu_cores as use_all_cpu_cores
from .batch import cameras_from_json as cameras_from_json
from .batch import orbit_cameras as orbit_cameras
from .batch import read_manifest as read_manifest
from .batch import render_batch as render_batch
from .batch import write_frames as write_frames
from .cache import enable_compilation_cache as enable_compilation_cache
from .camera import Camera as Camera
from .camera import camera_basis as camera_basis
from .camera import get_ray as get_ray
from .camera import image_height_for as image_height_for
from .camera import initialize as initialize
from .differentiable import SceneParams as SceneParams
from .differentiable import render_differentiable as render_differentiable
from .differentiable import scene_params as scene_params
from .hittable import HitRecord as HitRecord
from .hittable import Interval as Interval
from .hittable import ShapeKind as ShapeKind
from .hittable import nearest_hit as nearest_hit
from .hittable import register_shape as register_shape
from .image import linear_to_gamma as linear_to_gamma
from .image import save_linear as save_linear
from .image import save_png as save_png
from .image import show as show
from .image import to_uint8 as to_uint8
from .kinds import MaterialKind as MaterialKind
from .kinds import register_material as register_material
from .kinds import scatter as scatter
from .live import interactive as interactive
from .material import reflect as reflect
from .material import reflectance as reflectance
from .material import refract as refract
from .ray import Ray as Ray
from .ray import at as at
from .rendering import render as render
from .rendering import render_with_stats as render_with_stats
from .scene import BUILTIN_SCENES as BUILTIN_SCENES
from .scene import CameraSettings as CameraSettings
from .scene import ConstantSky as ConstantSky
from .scene import Dielectric as Dielectric
from .scene import GradientSky as GradientSky
from .scene import Lambertian as Lambertian
from .scene import Metal as Metal
from .scene import Scene as Scene
from .scene import SceneError as SceneError
from .scene import Sphere as Sphere
from .scene import builtin_scene as builtin_scene
from .scene import load_scene as load_scene
from .scene import save_scene as save_scene
from .trace import ray_color as ray_color
from .versions import check_pinned as check_pinned
from .wavefront import RenderStats as RenderStats
from .world import World as World
from .world import camera_from_settings as camera_from_settings
from .world import prepare as prepare

__version__ = "0.1.0"
