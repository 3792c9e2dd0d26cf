"""The numerical stress suite: float32 is the default everywhere, and it must not lie.

Each case renders (or traces) something whose right answer is known without a renderer, measures
how far raytrace's float32 result is from it, and says what error it tolerates. Most answers are
exact, thanks to the *white furnace*: under a constant white sky a convex Lambertian (or zero-fuzz
metal) ball of albedo 0.5 gives exactly 0.5 for every sample that sees it (one bounce, then the
sky) and the sky exactly 1, so a pixel wholly on the ball is exactly 0.5, one wholly off it exactly
1, and the summed darkening is ``0.5 ×`` the ball's projected area. Glass under a white sky is
exactly 1 wherever its light escapes. Any other value is a float32 lie: a self-hit, a ray trapped
inside the ball, a false hit or miss.

Every case is also measured in the deliberately naive mode (``render(..., naive=True)``: the
book's quadratic in float32, world coordinates, no knowledge of the sphere a ray left) to show what
each of raytrace's defences is for.

The package: ``measure`` (``Result``, ``Size``), ``oracles`` (float64 answers), ``scenes`` (the
scenes cases render), ``shapes`` (the self-hit and far-object cases for every shape kind),
``cases/`` (one module per group), ``suite`` (``cases``, ``run_cases``), ``report``
(``format_table``) and ``peak`` (the memory probe, run as its own process).
"""

from .cases.camera import large_image as large_image
from .cases.camera import narrow_vfov as narrow_vfov
from .cases.camera import one_pixel as one_pixel
from .cases.camera import one_sample as one_sample
from .cases.camera import vup_near_view as vup_near_view
from .cases.camera import wide_vfov as wide_vfov
from .cases.finite import HARD_RAYS as HARD_RAYS
from .cases.finite import checkify_bounces as checkify_bounces
from .cases.finite import checkify_nans as checkify_nans
from .cases.finite import fuzzed_scenes as fuzzed_scenes
from .cases.finite import gradients as gradients
from .cases.finite import non_finite_values as non_finite_values
from .cases.furnace import far_small_sphere as far_small_sphere
from .cases.furnace import far_sphere_reentry as far_sphere_reentry
from .cases.furnace import tangent_hits as tangent_hits
from .cases.furnace import tangent_rays as tangent_rays
from .cases.furnace import tiny_and_huge as tiny_and_huge
from .cases.furnace import zero_fuzz_metal as zero_fuzz_metal
from .cases.glass import coincident_twins as coincident_twins
from .cases.glass import inside_glass as inside_glass
from .cases.glass import nested_bubble as nested_bubble
from .cases.glass import overlapping as overlapping
from .cases.glass import overlapping_f32_f64 as overlapping_f32_f64
from .cases.ground import T_MIN_SWEEP as T_MIN_SWEEP
from .cases.ground import ground as ground
from .cases.ground import ground_t_min_sweep as ground_t_min_sweep
from .cases.moved import moved_scene as moved_scene
from .cases.precision import book_scene_f32_f64 as book_scene_f32_f64
from .measure import EXACT as EXACT
from .measure import Result as Result
from .measure import Size as Size
from .measure import f32_f64_agreement as f32_f64_agreement
from .oracles import ball_masks as ball_masks
from .oracles import cone_masks as cone_masks
from .oracles import disk_radius_px as disk_radius_px
from .oracles import pixel_rays as pixel_rays
from .oracles import stray_pixels as stray_pixels
from .peak import peak_mib as peak_mib
from .report import format_table as format_table
from .scenes import FUZZ_NUMBERS as FUZZ_NUMBERS
from .scenes import GREY as GREY
from .scenes import OFFSET_DIRECTION as OFFSET_DIRECTION
from .scenes import fill_vfov as fill_vfov
from .scenes import furnace_ball as furnace_ball
from .scenes import fuzzed_scene as fuzzed_scene
from .scenes import ground_scene as ground_scene
from .scenes import translated as translated
from .shapes import SHAPE_CASES as SHAPE_CASES
from .shapes import ShapeCase as ShapeCase
from .shapes import ball_reentries as ball_reentries
from .shapes import furnace_errors as furnace_errors
from .suite import BOOK_SCENES as BOOK_SCENES
from .suite import FAR_DISTANCES as FAR_DISTANCES
from .suite import MOVE_DISTANCES as MOVE_DISTANCES
from .suite import cases as cases
from .suite import run_cases as run_cases
