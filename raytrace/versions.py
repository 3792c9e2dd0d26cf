"""The course pin: the versions raytrace is taught with, and a check of the running ones.

"The same key gives the same image" holds for one set of library versions: JAX's random streams
and XLA's arithmetic have changed between releases. A course therefore pins one set, shipped as
``raytrace/constraints/course.txt`` (install with ``pip install -c`` that file). ``pinned()``
reads it, ``installed()`` says what this Python has, and ``check_pinned()`` warns, naming each
package whose version differs, so a notebook or a grader can say so before anyone compares
images.
"""

from __future__ import annotations

import warnings
from importlib import metadata, resources

PIN = "constraints/course.txt"


def pin_file():
    """The course pin as a file path (for ``pip install -c``)."""
    return resources.files("raytrace").joinpath(PIN)


def pinned() -> dict[str, str]:
    """``{package: version}`` of the course pin (names lower-case, as pip normalises them)."""
    text = resources.files("raytrace").joinpath(PIN).read_text("utf-8")
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        if not sep:
            raise ValueError(f"{PIN}: expected 'package==version', got {line!r}")
        out[name.strip().lower()] = version.strip()
    return out


def installed(names=None) -> dict[str, str | None]:
    """``{package: installed version or None}`` for ``names`` (default: the pinned ones)."""
    out = {}
    for name in pinned() if names is None else names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def check_pinned(warn: bool = True) -> dict[str, tuple[str, str | None]]:
    """``{package: (pinned, installed)}`` for every package whose installed version is not the
    pinned one (empty when all agree); with ``warn``, also one ``UserWarning`` naming them."""
    pin, have = pinned(), installed()
    differ = {name: (pin[name], have[name]) for name in pin if have[name] != pin[name]}
    if differ and warn:
        listed = ", ".join(
            f"{name} {got or 'missing'} (course pin {want})" for name, (want, got) in differ.items()
        )
        warnings.warn(
            f"raytrace: versions differ from the course pin: {listed}; images for the same key "
            "may differ from the course's. Install with: pip install -c "
            "raytrace/constraints/course.txt",
            UserWarning,
            stacklevel=2,
        )
    return differ


__all__ = ["check_pinned", "installed", "pinned"]
