# %% [markdown]
# # Exercise 3: viewport vectors, pixel deltas and `pixel00_loc`
#
# The viewport is spanned by two vectors: `viewport_u` across its top edge, left to right, and
# `viewport_v` down its left edge, **top to bottom**. Images count rows from the top, but `v`
# points up, so `viewport_v` runs along `-v`. Dividing them by the image's size gives the step from
# one pixel to the next, `pixel_delta_u` and `pixel_delta_v`. The first pixel's centre,
# `pixel00_loc`, is half a step in from the viewport's upper-left corner.

# %%
from raytrace.grading import check, score
from raytrace.grading.pictures import show_viewport

# %% [markdown]
# ## The viewport's edges
#
# `u` and `v` are the camera's unit vectors (exercise 1), `viewport_width` and `viewport_height`
# its size (exercise 2). Return `(viewport_u, viewport_v)`.


# %%
def viewport_vectors(u, v, viewport_width, viewport_height):
    """The vectors across the viewport's top edge and down its left edge."""
    ### BEGIN SOLUTION
    viewport_u = viewport_width * u
    viewport_v = viewport_height * -v
    ### END SOLUTION
    return viewport_u, viewport_v


# %%
check("viewport_vectors", viewport_vectors)

# %% [markdown]
# ## The pixel grid
#
# The camera sits at `center` and looks down `-w`; the viewport's centre is `focus_dist` in front
# of it. Return `(pixel00_loc, pixel_delta_u, pixel_delta_v)`: the step from one pixel to the next
# across the picture and down it, and the centre of the top-left pixel. A pixel is a small square
# of the viewport, not a point on its corner: find the viewport's upper-left corner first, then
# that square's centre.


# %%
def pixel_grid(center, w, focus_dist, viewport_u, viewport_v, image_width, image_height):
    """The centre of the top-left pixel and the steps to the next pixel right and down."""
    ### BEGIN SOLUTION
    pixel_delta_u = viewport_u / image_width
    pixel_delta_v = viewport_v / image_height
    viewport_upper_left = center - focus_dist * w - viewport_u / 2 - viewport_v / 2
    pixel00_loc = viewport_upper_left + 0.5 * (pixel_delta_u + pixel_delta_v)
    ### END SOLUTION
    return pixel00_loc, pixel_delta_u, pixel_delta_v


# %%
check("pixel_grid", pixel_grid)

# %% [markdown]
# ## Your picture
#
# Your viewport and pixel grid with the library's basis (left), the library's camera (right).
# A `viewport_v` that points up turns the picture upside down.

# %%
show_viewport(viewport_vectors, pixel_grid)

# %%
score("03-viewport-and-pixels", globals())
