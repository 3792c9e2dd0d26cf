"""Helpers shared by the tests: NumPy references, chi-square goodness of fit, a JSON Schema check.

One home for each, so the tests cannot drift apart (``np_unit`` and the chi-square threshold
used to exist in several copies that disagreed).
"""

import jax
import numpy as np
from jax.scipy.stats import chi2

P_VALUE = 1e-4
"""Goodness-of-fit tests reject below this p-value: a correct sampler essentially never fails
(and a fixed key makes every run identical anyway)."""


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


# --- JSON Schema, the subset docs/scene-format's schema uses ------------------------------------

_TYPES = {
    "object": lambda x: isinstance(x, dict),
    "array": lambda x: isinstance(x, list),
    "string": lambda x: isinstance(x, str),
    "integer": lambda x: isinstance(x, int) and not isinstance(x, bool),
    "number": lambda x: isinstance(x, (int, float)) and not isinstance(x, bool),
}


def schema_errors(doc, schema, root=None, path="$") -> list[str]:
    """Where ``doc`` breaks ``schema``: a list of ``"path: reason"`` (empty when it conforms).

    Covers the keywords ``raytrace/scene.schema.json`` uses: ``$ref`` (to ``#/$defs/...``),
    ``type``, ``const``, ``required``, ``properties``, ``additionalProperties: false``,
    ``items``, ``minItems``, ``maxItems``, ``minimum``, ``maximum``, ``exclusiveMinimum``,
    ``exclusiveMaximum``, ``anyOf`` and ``oneOf``; an unknown keyword is an error, so the schema
    cannot silently use one this check ignores.
    """
    root = schema if root is None else root
    known = {
        "$schema", "$id", "title", "description", "$defs", "$ref", "type", "const", "required",
        "properties", "additionalProperties", "items", "minItems", "maxItems", "minimum",
        "maximum", "exclusiveMinimum", "exclusiveMaximum", "anyOf", "oneOf",
    }  # fmt: skip
    unknown = set(schema) - known
    if unknown:
        raise ValueError(f"schema keyword(s) {sorted(unknown)} not supported at {path}")
    if "$ref" in schema:
        node = root
        for part in schema["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        return schema_errors(doc, node, root, path)
    if "type" in schema and not _TYPES[schema["type"]](doc):
        return [f"{path}: expected {schema['type']}, got {doc!r}"]
    errors = []
    if "const" in schema and doc != schema["const"]:
        errors.append(f"{path}: expected {schema['const']!r}, got {doc!r}")
    if isinstance(doc, dict):
        errors += [f"{path}.{k}: missing" for k in schema.get("required", []) if k not in doc]
        properties = schema.get("properties", {})
        for key, value in doc.items():
            if key in properties:
                errors += schema_errors(value, properties[key], root, f"{path}.{key}")
            elif schema.get("additionalProperties", True) is False:
                errors.append(f"{path}.{key}: not allowed")
    if isinstance(doc, list):
        if len(doc) < schema.get("minItems", 0) or len(doc) > schema.get("maxItems", len(doc)):
            errors.append(f"{path}: {len(doc)} items")
        if "items" in schema:
            for i, item in enumerate(doc):
                errors += schema_errors(item, schema["items"], root, f"{path}[{i}]")
    if _TYPES["number"](doc):
        bounds = [
            ("minimum", lambda b: doc >= b), ("maximum", lambda b: doc <= b),
            ("exclusiveMinimum", lambda b: doc > b), ("exclusiveMaximum", lambda b: doc < b),
        ]  # fmt: skip
        errors += [f"{path}: {doc} breaks {k} {schema[k]}" for k, ok in bounds
                   if k in schema and not ok(schema[k])]  # fmt: skip
    for key, need in (("anyOf", lambda n: n >= 1), ("oneOf", lambda n: n == 1)):
        if key in schema:
            passing = sum(not schema_errors(doc, s, root, path) for s in schema[key])
            if not need(passing):
                errors.append(f"{path}: matches {passing} of the {key} alternatives")
    return errors
