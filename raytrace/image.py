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


def linear_to_gamma(linear: ArrayLike) -> np.ndarray:
    """Gamma 2: ``sqrt(x)`` where ``x > 0``, else 0."""
    x = np.asarray(linear, np.float64)
    return np.sqrt(np.where(x > 0, x, 0.0))


def to_uint8(linear: ArrayLike) -> np.ndarray:
    """The book's 8-bit output: ``int(256 clamp(sqrt(x), 0, 0.999))``, ``[H, W, 3] uint8``."""
    return (256 * np.clip(linear_to_gamma(linear), 0.0, 0.999)).astype(np.uint8)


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
    matplotlib.image.imsave(buffer, to_uint8(_check_image(linear)), format="png")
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


__all__ = ["linear_to_gamma", "png_bytes", "save_linear", "save_png", "show", "to_uint8"]
