"""The peak memory of a render, measured in a fresh process.

``python -m raytrace.stress.peak W H SPP`` renders a ``W x H`` white furnace at ``SPP`` samples and
prints its own high-water mark in KiB. It reads it from ``/proc/self/status`` (``VmHWM``): Linux
carries ``ru_maxrss`` over an exec from the forked parent, so a big parent would make every child
look as big. ``peak_mib`` runs it.
"""

from __future__ import annotations

import re
import subprocess
import sys


def peak_mib(width: int, height: int, spp: int) -> float:
    """The peak memory (MiB) of a fresh process that renders a ``width x height`` furnace."""
    args = [sys.executable, "-m", "raytrace.stress.peak", str(width), str(height), str(spp)]
    out = subprocess.run(args, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1]) / 1024  # KiB


def _high_water_kib() -> int:
    try:
        with open("/proc/self/status") as f:
            return int(re.search(r"VmHWM:\s*(\d+) kB", f.read()).group(1))
    except OSError:  # not Linux
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def main(argv: list[str]) -> None:
    import jax

    import raytrace as rt

    rt.use_all_cpu_cores()
    w, h, spp = (int(x) for x in argv)
    scene = rt.scene.white_furnace_scene(0.5, image_width=w, image_height=h)
    image = rt.render(None, scene, jax.random.key(0), spp, 2)
    assert image.shape == (h, w, 3)
    print(_high_water_kib())


if __name__ == "__main__":
    main(sys.argv[1:])
