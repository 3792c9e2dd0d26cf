"""From linear radiance to 8 bits and PNG (``image``): the book's formula, value for value."""

import io
import math

import numpy as np
from PIL import Image

from raytrace import image


def _book(x: float) -> int:
    """The book's ``write_color`` for one channel, in Python floats (C++ doubles)."""
    g = math.sqrt(x) if x > 0 else 0.0
    return int(256 * min(max(g, 0.0), 0.999))


def test_eight_bits_are_the_books_formula_at_every_bin_edge_and_across_blocks():
    # Every edge (k/256)^2 and its float32 neighbours, where rounding could move a value to the
    # next bin, then random values over more than one block, and the odd ones.
    edges = ((np.arange(257) / 256.0) ** 2).astype(np.float32)
    below, above = np.nextafter(edges, np.float32(-1)), np.nextafter(edges, np.float32(2))
    rng = np.random.default_rng(0)
    noise = rng.uniform(-0.2, 1.5, image.BLOCK + 999).astype(np.float32)
    odd = np.array([np.nan, -0.0, np.inf, -np.inf, 1e-45, 0.999**2, 1.0], np.float32)
    values = np.concatenate([edges, below, above, noise, odd])
    got = image.to_uint8(values.reshape(1, -1, 1).repeat(3, axis=2))
    want = np.array([_book(float(v)) if not math.isnan(v) else 0 for v in values], np.uint8)
    assert got.shape == (1, values.size, 3) and got.dtype == np.uint8
    np.testing.assert_array_equal(got[0, :, 1], want)
    assert got[0, -7:, 0].tolist() == [0, 0, 255, 0, 0, 255, 255]


def test_the_png_holds_those_eight_bits():
    rng = np.random.default_rng(1)
    linear = rng.uniform(0, 1.2, (37, 53, 3)).astype(np.float32)
    decoded = np.asarray(Image.open(io.BytesIO(image.png_bytes(linear))).convert("RGB"))
    np.testing.assert_array_equal(decoded, image.to_uint8(linear))
