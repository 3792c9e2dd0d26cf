"""What a case returns (``Result``: the error, its tolerance, the naive mode's), how hard to
push (``Size``), and the statistics of float32 against float64."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import numpy as np

from ..rendering import render
from ..scene import (
    Scene,
)

EXACT = 1e-6
"""Slack for pixels that must be exact (an average of samples that are all 0.5 is exactly 0.5)."""


@dataclasses.dataclass(frozen=True)
class Result:
    """One measured error. ``error``: raytrace in float32; ``naive``: the same measure in the
    naive mode (None where not measured); the case passes when ``error <= tolerance``."""

    group: str
    case: str
    measure: str
    error: float
    tolerance: float
    naive: float | None = None

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


@dataclasses.dataclass(frozen=True)
class Size:
    """How hard to push: image width, samples per pixel, rays for the ray-level cases,
    independent runs for the float32/float64 comparisons, fuzzed scenes; ``naive``: also measure
    the naive mode."""

    width: int
    spp: int
    rays: int
    runs: int
    fuzz: int
    naive: bool = True

    @classmethod
    def of(cls, quick: bool, naive: bool = True) -> Size:
        if quick:
            return cls(32, 16, 1 << 20, 6, 12, naive)
        return cls(64, 64, 1 << 22, 8, 60, naive)


def render_image(scene: Scene, seed: int, spp: int, depth: int, naive=False, precision="float32"):
    """``rt.render`` of ``scene`` with ``key(seed)``, as a float64 NumPy image ``[H, W, 3]``."""
    image = render(None, scene, jax.random.key(seed), spp, depth, naive=naive, precision=precision)
    return np.asarray(image, np.float64)


def also_naive(size: Size, measure: Callable[[bool], object]):
    """``(measure(False), measure(True))``, the second None unless ``size.naive``."""
    return measure(False), (measure(True) if size.naive else None)


def unit64(v) -> np.ndarray:
    """``v / |v|`` over the last axis, in float64 NumPy (the oracles' side of a comparison)."""
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --- float32 against float64: statistics over independent runs ----------------------------


def _block_means(x: np.ndarray, block: int) -> np.ndarray:
    h, w = (s - s % block for s in x.shape[1:3])
    x = x[:, :h, :w].reshape(x.shape[0], h // block, block, w // block, block, 3)
    return x.mean(axis=(2, 4))


def f32_f64_agreement(scene: Scene, size: Size, spp: int, depth: int, block: int = 4):
    """``(mean z², max |z|)`` over 4x4-block means of ``size.runs`` independent float32 renders
    against as many float64 ones (other seeds): near 1 and a few when they agree within noise.
    A block without any noise must agree exactly (else ``mean z²`` is huge)."""
    runs = size.runs
    a = np.stack([render_image(scene, 100 + s, spp, depth) for s in range(runs)])
    b = np.stack([render_image(scene, 200 + s, spp, depth, precision="float64") for s in range(runs)])
    ba, bb = _block_means(a, block), _block_means(b, block)
    var = ba.var(axis=0, ddof=1) / runs + bb.var(axis=0, ddof=1) / runs
    noisy = var > 1e-12
    mismatched = np.sum(~noisy & (np.abs(ba.mean(0) - bb.mean(0)) > 1e-5))
    z = (ba.mean(0) - bb.mean(0))[noisy] / np.sqrt(var[noisy])
    return float(np.mean(z**2)) + 1e6 * float(mismatched), float(np.max(np.abs(z), initial=0))


def z_results(group, case, z2, zmax, size: Size) -> list[Result]:
    # A t-like statistic with nu = 2 (runs - 1) degrees of freedom has E[z^2] = nu / (nu - 2):
    # allow 60% over it, and 6 for the largest of a few hundred |z|.
    nu = 2 * (size.runs - 1)
    return [
        Result(group, case, "f32 vs f64: mean z^2 of 4x4 blocks", z2, 1.6 * nu / (nu - 2)),
        Result(group, case, "f32 vs f64: max |z| of 4x4 blocks", zmax, 6.0),
    ]
