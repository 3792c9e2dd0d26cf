# %% [markdown]
# # Exercise 5: practice with the camera
#
# Time to fly the camera. The lesson's scene has three balls on a yellow-green ground, each of
# radius 0.5: a **blue** one at `(0, 0, -1.2)`, a **glass** one at `(-1, 0, -1)` and a **metal**
# one at `(1, 0, -1)`. Each task below is a function returning camera settings,
#
#     dict(lookfrom=(x, y, z), lookat=(x, y, z), vup=(x, y, z), vfov=degrees)
#
# (`vup` defaults to `(0, 1, 0)` and `vfov` to 90, as in the book). The image is 400 x 225. The
# checks project the scene's points through your camera and measure the goal, so any camera that
# reaches it passes. Each picture is 400 x 225 too, with what the check measures drawn over it
# and written under it. Look at each picture, adjust, run the check again.

# %%
import math

import raytrace as rt
from raytrace.grading import check, grading, score
from raytrace.grading.pictures import show_practice

# %% [markdown]
# ## Fly it first
#
# Drag the camera around the scene before you write a number down: the sliders move it around
# `lookat` (orbit, elevation, distance) and zoom it (`vfov`), and the picture follows. The
# sliders need ipywidgets: in Colab they are there; elsewhere `pip install 'raytrace[notebook]'`
# and restart the kernel. (The grader skips this cell.)

# %%
if not grading():
    try:
        viewer = rt.interactive(rt.builtin_scene("lesson_camera"))
    except ImportError as err:
        print(err)
    else:
        display(viewer)  # noqa: F821 - Jupyter's display

# %% [markdown]
# ## 1. The glass ball in the middle
#
# Put the glass ball's centre in the centre of the image (within one pixel), from anywhere
# outside the balls and above the ground.


# %%
def centre_the_glass_ball():
    ### BEGIN SOLUTION
    # Whole question, "not centred": a camera whose aim misses the glass ball misses the task's
    # one goal (it keeps the point for settings the camera accepts).
    return dict(lookfrom=(-2.0, 1.0, 2.0), lookat=(-1.0, 0.0, -1.0), vfov=30.0)
    ### END SOLUTION


# %%
check("centre_the_glass_ball", centre_the_glass_ball)
show_practice(centre_the_glass_ball)

# %% [markdown]
# ## 2. All three balls
#
# Frame all three balls: each entirely inside the image, and together filling at least half of
# its width or height.


# %%
def frame_all_three_balls():
    ### BEGIN SOLUTION
    return dict(lookfrom=(0.0, 2.0, 3.0), lookat=(0.0, 0.0, -1.0), vfov=35.0)
    ### END SOLUTION


# %%
check("frame_all_three_balls", frame_all_three_balls)
show_practice(frame_all_three_balls)

# %% [markdown]
# ## 3. Zoom on the metal ball
#
# Make the metal ball fill 80% of the image height, entirely in the picture: its top and bottom
# edges on screen must be between 77% and 83% of the image's height apart (80% plus or minus 3
# points of the height, not 3% of 80%). Zoom with `vfov` or walk closer.
#
# You can compute it. Put the ball's centre in the middle of the view (`lookat` at its centre).
# Seen from a distance `d`, a ball of radius `r` has its edge at an angle `asin(r / d)` from its
# centre. But the picture is flat: a point at an angle `a` from the middle of the view lands
# `tan(a) / tan(vfov / 2)` of the way from the image's centre to its top edge (draw the triangle
# of lesson 05, section 3). Heights on screen go as the **tangent** of the angle, not as the angle.
# So "the angle the ball spans, divided by 0.8" is close when the ball is far away and small, and
# wrong close up, where the tangent bends away from the angle. Work out the `vfov` that puts the
# edge at 80% of the half-height.


# %%
def metal_ball_fills_80_percent():
    ### BEGIN SOLUTION
    lookfrom, lookat = (1.0, 1.0, 2.0), (1.0, 0.0, -1.0)
    d = math.dist(lookfrom, lookat)
    half_height = math.tan(math.asin(0.5 / d)) / 0.8
    return dict(lookfrom=lookfrom, lookat=lookat, vfov=2 * math.degrees(math.atan(half_height)))
    ### END SOLUTION


# %%
check("metal_ball_fills_80_percent", metal_ball_fills_80_percent)
show_practice(metal_ball_fills_80_percent)

# %% [markdown]
# ## 4. Upside down
#
# Turn the picture upside down without moving the camera under the ground: the blue ball in
# view, the world's up pointing down the picture. Only `vup` needs to change.


# %%
def upside_down():
    ### BEGIN SOLUTION
    # Whole question, "turned without vup": moving the camera under the ground to look up at the
    # scene breaks the rule and leaves the picture the right way up; the task is turning vup.
    return dict(lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.0, -1.0, 0.0), vfov=60.0)
    ### END SOLUTION


# %%
check("upside_down", upside_down)
show_practice(upside_down)

# %% [answer] why-glass-ball-changes-sides
# Turned upside down, the picture also swaps left and right: from `(-2, 2, 1)` the glass ball
# moves from the left of the blue ball to its right, although you only asked for "up" to point
# down. Explain why, from what the new `vup` does to the camera's frame. Write your answer here.

# %%
score("05-practice-camera", globals())
