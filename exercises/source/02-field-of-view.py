# %% [markdown]
# # Exercise 2: field of view and viewport size
#
# The viewport is the window, `focus_dist` in front of the camera, that the pixels tile. Seen
# from the camera it must span exactly the vertical field of view `vfov`, the angle from the
# bottom of the view to its top, given **in degrees**: draw the camera, the viewport's middle and
# its top edge as a triangle (lesson 05, section 3) and find how high the viewport must be.
#
# The width follows from the image's **real** shape. An image has a whole number of rows, so its
# real ratio `image_width / image_height` is not exactly the `aspect_ratio` asked for, and the
# viewport must follow the real one: otherwise pixels stop being square and a ball comes out as an
# oval.

# %%
import math

from raytrace.grading import check, score
from raytrace.grading.pictures import show_image_height, show_viewport_size

# %% [markdown]
# ## The image height
#
# Return the book's image height: the width over the aspect ratio, rounded **down** to whole
# pixels, and never less than 1. Return a Python `int`.


# %%
def image_height_for(image_width, aspect_ratio):
    """The image height in pixels for this width and requested aspect ratio."""
    ### BEGIN SOLUTION
    # Whole question, "ratio inverted": a height that is not the width over the aspect ratio
    # fails every size the checks try (the question is that one rule).
    return max(1, int(image_width / aspect_ratio))
    ### END SOLUTION


# %%
check("image_height_for", image_height_for)

# %% [markdown]
# Your images (left) and the book's (right) for a few widths and aspect ratios whose rows do not
# come out even, one square per pixel.

# %%
show_image_height(image_height_for)

# %% [markdown]
# ## The viewport's size
#
# Return `(viewport_width, viewport_height)` for a camera with this `vfov` (degrees),
# `focus_dist`, `image_width` and requested `aspect_ratio`. Use your `image_height_for`.


# %%
def viewport_size(vfov, focus_dist, image_width, aspect_ratio):
    """(viewport_width, viewport_height) in scene units."""
    ### BEGIN SOLUTION
    theta = math.radians(vfov)
    h = math.tan(theta / 2)
    viewport_height = 2 * h * focus_dist
    image_height = image_height_for(image_width, aspect_ratio)
    viewport_width = viewport_height * (image_width / image_height)
    ### END SOLUTION
    return viewport_width, viewport_height


# %%
check("viewport_size", viewport_size)

# %% [markdown]
# ## Your picture
#
# The scene at `vfov = 40` through a viewport of your size (left) and the library's (right), and
# below, the viewport of a 7-pixel-wide image asked for at 2:1 (3 rows), divided into its pixels:
# they should be square. Try other values of `vfov`: a small `vfov` is a telephoto lens, a large
# one a wide angle.

# %%
show_viewport_size(viewport_size, vfov=40.0)

# %%
score("02-field-of-view", globals())
