"""Helpers shared by the tests: NumPy references, chi-square goodness of fit, a JSON Schema check,
a prepared render.

One home for each, so the tests cannot drift apart (``np_unit`` and the chi-square threshold
used to exist in several copies that disagreed).
"""

import jax
import jsonschema
import numpy as np
from jax.scipy.stats import chi2

from raytrace import wavefront

P_VALUE = 1e-4
"""Goodness-of-fit tests reject below this p-value: a correct sampler essentially never fails
(and a fixed key makes every run identical anyway)."""


def render_prepared(camera, world, key, samples_per_pixel, max_depth, **options):
    """``rt.render`` of an already prepared ``(camera, world)`` (one camera, ``world.prepare``,
    perhaps changed: ``accel.without_clusters``, other clusters): ``(image, stats)``.
    ``options``: ``wavefront.trace_prepared``'s."""
    stack = jax.tree.map(lambda x: x[None], camera)
    image, stats = wavefront.trace_prepared(
        stack, world, key[None], samples_per_pixel, max_depth, **options
    )
    return image[0], stats


def np_unit(a) -> np.ndarray:
    """``a / |a|`` along the last axis, in float64."""
    a = np.asarray(a, np.float64)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def chi2_p_value(stat: float, dof: int) -> float:
    """P(X > stat) for X ~ chi-square(dof) (``jax.scipy.stats.chi2.sf``, in float64)."""
    with jax.enable_x64(True):
        return float(chi2.sf(np.float64(stat), np.float64(dof)))


def chi2_uniform(samples, bins: int, lo: float, hi: float) -> float:
    """The chi-square statistic of ``samples`` against the uniform distribution on [lo, hi]."""
    samples = np.asarray(samples, np.float64).ravel()
    assert samples.min() >= lo and samples.max() <= hi
    counts, _ = np.histogram(samples, bins=bins, range=(lo, hi))
    expected = samples.size / bins
    return float(np.sum((counts - expected) ** 2 / expected))


def assert_uniform(samples, lo: float, hi: float, bins: int = 20) -> None:
    stat = chi2_uniform(samples, bins, lo, hi)
    p = chi2_p_value(stat, bins - 1)
    assert p > P_VALUE, f"chi-square {stat:.1f} with {bins - 1} dof: p = {p:.2g}"


def assert_uniform_2d(x, y, range_x, range_y, bins: int = 10) -> None:
    counts, _, _ = np.histogram2d(np.ravel(x), np.ravel(y), bins=bins, range=[range_x, range_y])
    expected = np.size(x) / bins**2
    stat = float(np.sum((counts - expected) ** 2 / expected))
    p = chi2_p_value(stat, bins**2 - 1)
    assert p > P_VALUE, f"chi-square {stat:.1f} with {bins**2 - 1} dof: p = {p:.2g}"


# --- JSON Schema ----------------------------------------------------------------------------------


def schema_errors(doc, schema) -> list[str]:
    """Where ``doc`` breaks ``schema`` (a JSON Schema, checked by ``jsonschema`` under the draft
    its ``$schema`` names): a list of ``"path: reason"``, the path in JSONPath (``$.camera.vfov``,
    ``$.spheres[1].material``); empty when it conforms."""
    validator = jsonschema.validators.validator_for(schema)
    validator.check_schema(schema)  # a broken schema is an error, not a pass
    errors = validator(schema).iter_errors(doc)
    return sorted(f"{e.json_path}: {e.message}" for e in errors)
