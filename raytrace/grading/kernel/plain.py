"""Plain data between the grader and a student's kernel: values in, values out, nothing else.

The grader never runs a student's code and never unpickles anything a kernel sends. A call's
arguments and its result cross as JSON made only of these shapes, and :func:`decode` checks every
piece of it (types, dtypes, sizes, depth) before the grader looks at it:

* ``{"py": x}``: a Python ``int``, ``float``, ``bool``, ``str`` or ``None``;
* ``{"array": [shape], "dtype": "float32", "data": base64}``: a NumPy or JAX array (also a
  NumPy scalar), little-endian bytes;
* ``{"key": "threefry2x32", "data": <array>}``: a typed JAX PRNG key array;
* ``{"seq": [...], "tuple": true}``: a tuple or list;
* ``{"record": "Ray", "fields": {"origin": ..., ...}}``: a NamedTuple or dataclass (``Ray``,
  ``Camera``), read back as an object with those attributes (and, for NamedTuples, unpackable);
* ``{"dict": {"key": ...}}``: a dict with string keys;
* ``{"other": "TypeName"}``: anything else, kept only as its type's name.

The same functions serve the notebook's own check cells, so a check sees exactly the same values
whether the function ran in the student's kernel or in the grader's sandbox.
"""

from __future__ import annotations

import base64
import dataclasses
import math
from typing import Any

import numpy as np

MAX_BYTES = 64 * 2**20  # array bytes in one message: far above any honest answer
MAX_DEPTH = 12
MAX_ITEMS = 100_000
DTYPES = frozenset(
    {"bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
     "float16", "float32", "float64"}
)  # fmt: skip


class PlainError(ValueError):
    """A message that is not plain data of the shapes above (names what is wrong)."""


class Other:
    """A value that has no plain form: only its type's name crossed."""

    def __init__(self, type_name: str):
        self.type_name = type_name

    def __repr__(self) -> str:
        return f"<{self.type_name}>"


@dataclasses.dataclass(frozen=True)
class Record:
    """A NamedTuple or dataclass read back: its fields as attributes, in order."""

    type_name: str
    fields: tuple[tuple[str, Any], ...]
    unpacks: bool = False  # a NamedTuple can also be unpacked like a tuple

    def __getattr__(self, name):
        for key, value in object.__getattribute__(self, "fields"):
            if key == name:
                return value
        raise AttributeError(name)

    def __iter__(self):
        if not self.unpacks:
            raise TypeError(f"{self.type_name} cannot be unpacked")
        return iter(value for _, value in self.fields)

    def __len__(self):
        if not self.unpacks:
            raise TypeError(f"{self.type_name} has no length")
        return len(self.fields)


# --- encoding -------------------------------------------------------------------------------------


def encode(value: Any, _depth: int = 0) -> Any:
    """``value`` as plain JSON-ready data (see the module docstring)."""
    if _depth > MAX_DEPTH:
        raise PlainError(f"nested more than {MAX_DEPTH} deep")
    if value is None or isinstance(value, (bool, int, float, str)):
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63:
            raise PlainError("an integer too large to send")
        if isinstance(value, str) and len(value) > 10_000:
            value = value[:10_000]
        if isinstance(value, float) and not math.isfinite(value):
            return {"py": repr(value), "float": True}
        return {"py": value}
    key = _key_data(value)
    if key is not None:
        return {"key": key[0], "data": encode(key[1], _depth + 1)}
    if hasattr(value, "_fields") and isinstance(value, tuple):  # a NamedTuple (Ray)
        return {
            "record": type(value).__name__,
            "unpacks": True,
            "fields": {f: encode(getattr(value, f), _depth + 1) for f in value._fields},
        }
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # Camera
        return {
            "record": type(value).__name__,
            "fields": {
                f.name: encode(getattr(value, f.name), _depth + 1)
                for f in dataclasses.fields(value)
            },
        }
    if isinstance(value, Record):
        return {
            "record": value.type_name,
            "unpacks": value.unpacks,
            "fields": {k: encode(v, _depth + 1) for k, v in value.fields},
        }
    if isinstance(value, (tuple, list)):
        if len(value) > MAX_ITEMS:
            raise PlainError(f"a sequence of {len(value)} items")
        return {"seq": [encode(v, _depth + 1) for v in value], "tuple": isinstance(value, tuple)}
    if isinstance(value, dict):
        if len(value) > MAX_ITEMS:
            raise PlainError(f"a dict of {len(value)} items")
        return {"dict": {str(k): encode(v, _depth + 1) for k, v in value.items()}}
    if hasattr(value, "__array__") or isinstance(value, np.generic):
        try:
            array = np.asarray(value)
        except Exception:  # noqa: BLE001 - a tracer or a broken __array__: not plain
            return {"other": type(value).__name__}
        if array.dtype.name not in DTYPES:
            return {"other": f"{type(value).__name__} of dtype {array.dtype.name}"}
        if array.nbytes > MAX_BYTES:
            raise PlainError(f"an array of {array.nbytes} bytes")
        array = np.asarray(array, dtype=array.dtype.newbyteorder("<"), order="C")  # 0-d stays 0-d
        return {
            "array": list(array.shape),
            "dtype": array.dtype.name,
            "data": base64.b64encode(array.tobytes()).decode("ascii"),
        }
    return {"other": type(value).__name__}


def _key_data(value):
    """``(impl name, key data)`` of a typed JAX key array, else None (JAX not imported: None)."""
    import sys

    jax = sys.modules.get("jax")
    if jax is None or not isinstance(value, jax.Array):
        return None
    if not jax.dtypes.issubdtype(value.dtype, jax.dtypes.prng_key):
        return None
    impl = str(jax.random.key_impl(value))
    return impl, np.asarray(jax.random.key_data(value))


# --- decoding -------------------------------------------------------------------------------------


def decode(data: Any, *, keys: bool = True) -> Any:
    """The value :func:`encode` made, checked piece by piece (:class:`PlainError` when it is not
    plain data). Arrays come back as NumPy arrays; ``keys=False`` keeps a PRNG key as
    its raw ``uint32`` data instead of building a JAX key."""
    budget = [MAX_BYTES, MAX_ITEMS]
    return _decode(data, 0, budget, keys)


def _decode(data, depth, budget, keys):
    if depth > MAX_DEPTH:
        raise PlainError(f"nested more than {MAX_DEPTH} deep")
    if not isinstance(data, dict) or len(data) > 4:
        raise PlainError(f"expected a tagged object, got {type(data).__name__}")
    budget[1] -= 1
    if budget[1] < 0:
        raise PlainError(f"more than {MAX_ITEMS} values")
    if "py" in data:
        value = data["py"]
        if data.get("float") is True and value in ("nan", "inf", "-inf"):
            return float(value)
        if value is None or isinstance(value, (bool, int, float, str)):
            if isinstance(value, float) and not math.isfinite(value):
                raise PlainError("a bare non-finite float")
            return value
        raise PlainError(f"a 'py' value of type {type(value).__name__}")
    if "array" in data:
        return _decode_array(data, budget)
    if "key" in data:
        raw = _decode(data.get("data"), depth + 1, budget, keys)
        if not isinstance(raw, np.ndarray) or raw.dtype != np.uint32:
            raise PlainError("a key whose data is not uint32")
        impl = data["key"]
        if impl not in ("threefry2x32", "rbg", "unsafe_rbg"):
            raise PlainError(f"an unknown key implementation {impl!r}")
        if not keys:
            return raw
        import jax

        return jax.random.wrap_key_data(raw, impl=impl)
    if "seq" in data:
        seq = data["seq"]
        if not isinstance(seq, list):
            raise PlainError("a 'seq' that is not a list")
        items = [_decode(v, depth + 1, budget, keys) for v in seq]
        return tuple(items) if data.get("tuple") is True else items
    if "record" in data:
        name, fields = data["record"], data.get("fields")
        if not isinstance(name, str) or not isinstance(fields, dict):
            raise PlainError("a malformed record")
        return Record(
            name[:100],
            tuple((str(k)[:100], _decode(v, depth + 1, budget, keys)) for k, v in fields.items()),
            data.get("unpacks") is True,
        )
    if "dict" in data:
        items = data["dict"]
        if not isinstance(items, dict):
            raise PlainError("a 'dict' that is not an object")
        return {str(k)[:200]: _decode(v, depth + 1, budget, keys) for k, v in items.items()}
    if "other" in data:
        return Other(str(data["other"])[:200])
    raise PlainError(f"an object tagged {sorted(data)!r}")


def _decode_array(data, budget):
    shape, dtype, text = data.get("array"), data.get("dtype"), data.get("data")
    if not isinstance(shape, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and 0 <= n for n in shape
    ):
        raise PlainError("an array with a bad shape")
    if len(shape) > 8:
        raise PlainError(f"an array of rank {len(shape)}")
    if dtype not in DTYPES or not isinstance(text, str):
        raise PlainError(f"an array of dtype {str(dtype)[:40]!r}")
    item = np.dtype(dtype).newbyteorder("<")
    count = math.prod(shape)
    size = count * item.itemsize
    budget[0] -= size
    if budget[0] < 0 or len(text) > 4 * (size // 3 + 3):
        raise PlainError("arrays larger than the message limit")
    try:
        raw = base64.b64decode(text, validate=True)
    except ValueError as err:
        raise PlainError("an array whose data is not base64") from err
    if len(raw) != size:
        raise PlainError(f"an array of shape {tuple(shape)} with {len(raw)} bytes")
    return np.frombuffer(raw, dtype=item).reshape(shape).astype(item.newbyteorder("="))


def to_plain(value: Any) -> Any:
    """``decode(encode(value))``: what a check sees of ``value``, wherever it was computed."""
    return decode(encode(value))

