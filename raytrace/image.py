"""From linear radiance to what a screen shows: gamma, clamping, 8 bits, PNG.

Accuracy is measured on the linear image; only display goes through this module. The book's
"gamma 2" takes ``sqrt`` of each channel (0 for non-positive values), clamps to ``[0, 0.999]`` and
writes ``int(256 x)``, so 8-bit values run 0..255 with equal-width bins.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from jax.typing import ArrayLike

from .files import write_atomic

PNG_LEVEL = 1
"""zlib's level for the PNGs written here. A render is noise to a compressor: a 3840x2160 frame
took 3.9 s at zlib's default level (6) and 0.85 s at 1, for a file 1.4% bigger (14.39 MB
against 14.20)."""

BLOCK = 1 << 16
"""Values converted at a time by ``to_uint8``: a block's float64 copy stays in a core's cache
(a 4K frame: 1.5 s converted whole, with an array of every step's temporaries)."""


def linear_to_gamma(linear: ArrayLike) -> np.ndarray:
    """Gamma 2: ``sqrt(x)`` where ``x > 0``, else 0 (NaN too), in float64 as the book's C++."""
    x = np.array(linear, np.float64)  # our own copy: the steps below work in place
    np.fmax(x, 0.0, out=x)  # negative and NaN: 0
    return np.sqrt(x, out=x)


def to_uint8(linear: ArrayLike) -> np.ndarray:
    """The book's 8-bit output: ``int(256 clamp(sqrt(x), 0, 0.999))``, ``[H, W, 3] uint8``
    (any shape, in fact), computed ``BLOCK`` values at a time."""
    x = np.asarray(linear)
    flat, out = x.reshape(-1), np.empty(x.size, np.uint8)
    for start in range(0, flat.size, BLOCK):
        gamma = linear_to_gamma(flat[start : start + BLOCK])
        np.clip(gamma, 0.0, 0.999, out=gamma)
        gamma *= 256
        out[start : start + BLOCK] = gamma  # truncates toward 0, as C++'s int() does
    return out.reshape(x.shape)


def _check_image(linear: ArrayLike) -> np.ndarray:
    x = np.asarray(linear)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"expected an image of shape (H, W, 3), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the image holds {int(np.sum(~np.isfinite(x)))} non-finite values")
    return x


def png_bytes(linear: ArrayLike) -> bytes:
    """The gamma-corrected PNG of a linear image, as bytes."""
    import matplotlib.image

    buffer = io.BytesIO()
    matplotlib.image.imsave(
        buffer, to_uint8(_check_image(linear)), format="png",
        pil_kwargs={"compress_level": PNG_LEVEL},
    )  # fmt: skip
    return buffer.getvalue()


def save_png(linear: ArrayLike, path: str | os.PathLike) -> None:
    """Write the gamma-corrected PNG atomically (a temporary file renamed into place)."""
    write_atomic(Path(path), png_bytes(linear))


def save_linear(linear: ArrayLike, path: str | os.PathLike) -> None:
    """Write the linear float32 image ``(H, W, 3)`` as ``.npy``, atomically."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(_check_image(linear), np.float32))
    write_atomic(Path(path), buffer.getvalue())


def show(linear: ArrayLike, title: str | None = None, ax=None):
    """Show a linear image with matplotlib (gamma-corrected, as it would be saved)."""
    import matplotlib.pyplot as plt

    if ax is None:
        height, width = np.shape(linear)[:2]
        scale = 6.0 / max(width, height)
        _, ax = plt.subplots(figsize=(max(2.0, width * scale), max(2.0, height * scale)))
    ax.imshow(to_uint8(_check_image(linear)), interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    return ax


__all__ = [
    "BLOCK", "PNG_LEVEL", "linear_to_gamma", "png_bytes", "save_linear", "save_png", "show",
    "to_uint8",
]  # fmt: skip
