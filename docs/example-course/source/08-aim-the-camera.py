# %% [markdown]
# # Exercise 8: aim the camera at a sphere
#
# A course's own exercise (see `docs/authoring.md` in raytrace). Given where the camera stands,
# `lookfrom`, and a sphere (its `center` and `radius`), choose `lookat` and `vfov` so that the
# sphere's centre lands in the middle of a 400 x 225 picture and the sphere fills half of the
# picture's height. `vup` stays `(0, 1, 0)`.
#
# Seen from a distance `d`, the sphere's edge is an angle `asin(radius / d)` away from its centre.
# Lesson 05, section 3 says where on the picture a point at an angle from the view's middle lands.

# %%
import math

import numpy as np

import raytrace as rt
from raytrace.grading import check, grading, score

# %% [markdown]
# ## Your function
#
# Return `dict(lookat=(x, y, z), vfov=degrees)`.


# %%
def aim_at_sphere(lookfrom, center, radius):
    """The camera settings that centre the sphere and fill half the picture's height with it."""
    ### BEGIN SOLUTION
    distance = math.dist(lookfrom, center)
    half_height = math.tan(math.asin(radius / distance)) / 0.5
    return {"lookat": tuple(center), "vfov": 2 * math.degrees(math.atan(half_height))}
    ### END SOLUTION


# %%
check("aim_at_sphere", aim_at_sphere)

# %% [markdown]
# ## Your picture
#
# The sphere through your camera, 400 x 225, the picture's middle marked `+`: it should sit on
# the mark and reach a quarter of the height above and below it. (A course's pictures are its own
# code: this one runs only in your notebook, never in the grader.)

# %%
if not grading():
    import matplotlib.pyplot as plt

    lookfrom, center, radius = (3.0, 2.0, 4.0), (0.0, 0.0, -1.0), 0.5
    try:
        settings = aim_at_sphere(lookfrom, center, radius)
    except NotImplementedError:
        print("write aim_at_sphere first")
    else:
        camera = rt.initialize(image_width=400, image_height=225, lookfrom=lookfrom, **settings)
        k = np.arange(2000) + 0.5  # points spread over the sphere
        z, turn = 1 - 2 * k / 2000, np.pi * (1 + 5**0.5) * k
        ring = np.sqrt(1 - z * z)
        points = np.asarray(center) + radius * np.stack(
            [ring * np.cos(turn), ring * np.sin(turn), z], -1
        )
        c, p00, du, dv, w = (
            np.asarray(a, np.float64)
            for a in (camera.center, camera.pixel00_loc, camera.pixel_delta_u,
                      camera.pixel_delta_v, camera.w)
        )  # fmt: skip
        d = points - c
        on_viewport = c + d * (((p00 - c) @ w) / (d @ w))[:, None] - p00
        x, y = on_viewport @ du / (du @ du) + 0.5, on_viewport @ dv / (dv @ dv) + 0.5
        plt.figure(figsize=(5, 2.9))
        plt.scatter(x, y, s=1)
        plt.plot([200], [112.5], "k+", ms=12)
        plt.xlim(0, 400)
        plt.ylim(225, 0)
        plt.gca().set_aspect("equal")
        plt.title("the sphere through your camera, 400 x 225")
        plt.show()

# %%
score("08-aim-the-camera", globals())
