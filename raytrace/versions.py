"""The course pin: the versions raytrace is taught with, and a check of the running ones.

"The same key gives the same image" holds for one set of library versions: JAX's random streams
and XLA's arithmetic have changed between releases. A course therefore pins one set, shipped as
``raytrace/constraints/course.txt`` (install with ``pip install -c`` that file). ``pinned()``
reads it, ``installed()`` says what is on disk, ``loaded()`` what this running Python has
imported (after a ``pip install`` in a notebook the two differ until the kernel restarts), and
``check_pinned()`` warns, naming each package whose version differs, so a notebook or a grader
can say so before anyone compares images.
"""

from __future__ import annotations

import sys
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


# The module each pinned distribution is imported as (where the two names differ).
MODULES = {"pillow": "PIL"}


def installed(names=None) -> dict[str, str | None]:
    """``{package: installed version or None}`` for ``names`` (default: the pinned ones), as on
    disk: what the next Python to start would import."""
    out = {}
    for name in pinned() if names is None else names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def loaded(names=None) -> dict[str, str | None]:
    """``{package: the version this running Python has imported, or None if not imported}``.
    After a ``pip install`` in a running notebook the two can differ: the old version stays in
    memory until the kernel restarts."""
    out = {}
    for name in pinned() if names is None else names:
        module = sys.modules.get(MODULES.get(name, name))
        out[name] = getattr(module, "__version__", None) if module is not None else None
    return out


def check_pinned(warn: bool = True) -> dict[str, tuple[str, str | None]]:
    """``{package: (pinned, the version in use)}`` for every package whose installed version,
    or the version this running Python has loaded, is not the pinned one (empty when all
    agree); with ``warn``, also one ``UserWarning`` naming them and the command that fixes it."""
    pin, have, running = pinned(), installed(), loaded()
    differ = {}
    for name, want in pin.items():
        # Report the version that is not the pin: the loaded one if it differs, else the one
        # on disk (which the next kernel will load).
        stale = running[name] is not None and running[name] != want
        got = running[name] if stale else have[name]
        if have[name] != want or (running[name] is not None and running[name] != want):
            differ[name] = (want, got)
    if differ and warn:
        listed = ", ".join(
            f"{name} {got or 'missing'} (course pin {want})" for name, (want, got) in differ.items()
        )
        restart = any(running[n] is not None and running[n] != have[n] for n in differ)
        warnings.warn(
            f"raytrace: versions differ from the course pin: {listed}; images for the same key "
            f"may differ from the course's. Install them with: pip install -c {pin_file()} "
            + " ".join(f"{n}=={v}" for n, v in pin.items())
            + (" (then restart the kernel: this one has other versions loaded)" if restart else ""),
            UserWarning,
            stacklevel=2,
        )
    return differ


__all__ = ["check_pinned", "installed", "loaded", "pinned"]
