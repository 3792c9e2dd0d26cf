"""Progress reports for a long render: a bar in a notebook, a line in a terminal.

``rt.render(..., progress=True)`` (and ``render_batch``, ``render_seeds``) reports between kernel
calls. ``resolve`` turns the ``progress`` argument into the callback the renderer calls:

* ``True`` in Jupyter or Colab: a ``tqdm.auto`` bar (the ``notebook`` extra) of samples done,
  with the rays per second beside it;
* ``True`` elsewhere (or without tqdm): the terminal line, rewritten in place with ``\\r`` on a
  terminal and one line per report otherwise:
  ``render: 4096/16384 samples (25%), 1.23 M rays/s, 3.1 s left``;
* ``False`` or ``None``: no reports; a callable: called with each :class:`~raytrace.wavefront.Progress`.

The rates leave out the first report's work: compiling is over by then.
"""

from __future__ import annotations

import sys


def per_second(rate: float, what: str) -> str:
    """``850 rays/s``, ``12.3 k rays/s``, ``0.85 M rays/s``."""
    if not rate < 1e5:  # also nan
        return f"{rate / 1e6:.2f} M {what}/s"
    return f"{rate / 1e3:.1f} k {what}/s" if rate >= 1e3 else f"{rate:.0f} {what}/s"


class _Rates:
    """Samples and rays per second since the first report."""

    def __init__(self):
        self.first = None

    def __call__(self, report) -> tuple[float, float, float]:
        if self.first is None:
            self.first = (report.samples_done, report.segments, report.seconds)
        d0, s0, t0 = self.first
        elapsed = report.seconds - t0
        rate = (report.samples_done - d0) / elapsed if elapsed > 0 else 0.0
        rays = (report.segments - s0) / elapsed if elapsed > 0 else float("nan")
        return elapsed, rate, rays


class TerminalLine:
    """The progress line on ``stream`` (default stderr): rewritten in place on a terminal, one
    line per report otherwise."""

    def __init__(self, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.in_place = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = 0
        self._rates = _Rates()

    def __call__(self, report) -> None:
        done, total = report.samples_done, report.samples_total
        elapsed, rate, rays = self._rates(report)
        left = f"{(total - done) / rate:.1f} s left" if rate > 0 else "estimating time left"
        speed = per_second(rays, "rays") if elapsed > 0 else "measuring rays/s"
        line = f"render: {done}/{total} samples ({100 * done // total}%), {speed}, {left}"
        if self.in_place:
            self.stream.write("\r" + line.ljust(self.width) + ("\n" if done >= total else ""))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


class NotebookBar:
    """A ``tqdm.auto`` bar of samples, closed when the render is done."""

    def __init__(self, **tqdm_options):
        from tqdm.auto import tqdm

        self._tqdm, self._options, self.bar = tqdm, tqdm_options, None
        self._rates = _Rates()

    def __call__(self, report) -> None:
        if self.bar is None:
            options = {"desc": "render", "unit": "sample", "unit_scale": True}
            self.bar = self._tqdm(total=report.samples_total, **{**options, **self._options})
        elapsed, _, rays = self._rates(report)
        self.bar.update(report.samples_done - self.bar.n)
        if elapsed > 0:
            self.bar.set_postfix_str(per_second(rays, "rays"), refresh=False)
        if report.samples_done >= report.samples_total:
            self.bar.close()


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (or Colab's), where a bar draws as a widget."""
    if "google.colab" in sys.modules:
        return True
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def resolve(progress):
    """The callback for a ``progress`` argument (see the module docstring)."""
    if progress is None or progress is False:
        return None
    if progress is True:
        if in_notebook():
            try:
                return NotebookBar()
            except ImportError:  # no notebook extra: the line still works
                pass
        return TerminalLine()
    if not callable(progress):
        raise TypeError(
            f"progress must be True, False, None or a callable taking a Progress, got {progress!r}"
        )
    return progress


__all__ = ["NotebookBar", "TerminalLine", "in_notebook", "per_second", "resolve"]
