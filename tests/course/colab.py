"""A notebook's setup cell in a stand-in Colab, in a real kernel: ``python tests/course/colab.py``.

The runtime is made the way Colab's is: a Python with its own, older JAX and NumPy, imported when
the kernel starts (with ``google.colab``, here a stand-in whose ``output.enable_custom_widget_manager``
leaves a mark), and no raytrace. The exercise notebook is built with ``raytrace exercises
--install-source WHEEL`` and run with nbclient:

1. its setup cell installs raytrace from the wheel and the course's pinned versions, sees that the
   kernel still has the old ones loaded, says so in one line and restarts the kernel;
2. in the restarted kernel (Colab restarts it by itself) the setup cell runs again: nothing to
   install, the widget manager turned on, and the kernel's JAX and NumPy are the pinned ones;
3. the solution's cells then score full marks in that kernel.

Needs the network (PyPI) and minutes; ``.ci/course`` runs it. Exits 0 when every step holds.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError

ROOT = Path(__file__).resolve().parents[2]
OLD = ["jax==0.8.0", "jaxlib==0.8.0", "numpy==2.1.3", "ipykernel", "matplotlib==3.9.4"]
STARTUP = """\
import jax, numpy  # Colab's runtime starts with its own versions imported
import google.colab
"""
COLAB_OUTPUT = """\
import pathlib
def enable_custom_widget_manager():
    pathlib.Path(__file__).with_name("widgets-enabled").write_text("yes")
"""


def sh(*cmd, **kw):
    print("+", " ".join(map(str, cmd)), flush=True)
    return subprocess.run(cmd, check=True, **kw)


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="raytrace-colab-"))
    venv = work / "runtime"
    sh(sys.executable, "-m", "venv", str(venv))
    python = venv / "bin" / "python"
    sh(python, "-m", "pip", "install", "-q", *OLD)
    site = Path(subprocess.run([python, "-c", "import site; print(site.getsitepackages()[0])"],
                               capture_output=True, text=True, check=True).stdout.strip())  # fmt: skip
    (site / "google" / "colab").mkdir(parents=True)
    (site / "google" / "__init__.py").write_text("")
    (site / "google" / "colab" / "__init__.py").write_text("from . import output\n")
    (site / "google" / "colab" / "output.py").write_text(COLAB_OUTPUT)
    home = work / "home"
    startup = home / ".ipython" / "profile_default" / "startup"
    startup.mkdir(parents=True)
    (startup / "00-colab.py").write_text(STARTUP)
    kernels = work / "kernels" / "colab"
    kernels.mkdir(parents=True)
    (kernels / "kernel.json").write_text(json.dumps({
        "argv": [str(python), "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "stand-in Colab", "language": "python",
        "env": {"HOME": str(home), "PIP_DISABLE_PIP_VERSION_CHECK": "1"}}))  # fmt: skip
    wheels = work / "wheels"
    sh(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(wheels))
    wheel = next(wheels.glob("raytrace-*.whl"))
    sh(sys.executable, "-m", "raytrace", "exercises", "--source", str(ROOT / "exercises" / "source"),
       "--out", str(work / "student"), "--solutions", str(work / "solved"),
       "--install-source", str(wheel))  # fmt: skip
    nb = nbformat.read(work / "solved" / "01-camera-basis.ipynb", as_version=4)
    setup = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code")
    import os

    os.environ["JUPYTER_PATH"] = str(work)  # the stand-in Colab's kernelspec
    failures = []

    def kernel():
        client = NotebookClient(nb, timeout=900, kernel_name="colab",
                                resources={"metadata": {"path": str(work)}})  # fmt: skip
        client.km = client.create_kernel_manager()
        client.start_new_kernel()
        client.start_new_kernel_client()
        return client

    def text(cell) -> str:
        return "".join(o.get("text", "") + o.get("evalue", "") for o in cell.get("outputs", []))

    first = kernel()
    try:
        first.execute_cell(nb.cells[setup], setup)
        failures.append("first run: the kernel did not restart")
    except DeadKernelError:  # the setup cell ended the kernel, as it should have
        pass
    said = text(nb.cells[setup])
    print(said, flush=True)
    restarts = [line for line in said.splitlines() if line.startswith("Restarting the kernel")]
    if len(restarts) != 1 or "jax 0.8.0" not in restarts[0] or "numpy 2.1.3" not in restarts[0]:
        failures.append(f"first run: no one-line restart naming the old versions: {said!r}")

    second = kernel()  # Colab restarts the runtime by itself; here, a new kernel
    nb.cells[setup].outputs = []
    second.execute_cell(nb.cells[setup], setup)
    if "Restarting" in text(nb.cells[setup]) or "rror" in text(nb.cells[setup]):
        failures.append(f"second run: {text(nb.cells[setup])!r}")
    check = nbformat.v4.new_code_cell(
        "import jax, numpy, raytrace.versions as v\n"
        "print('loaded', jax.__version__, numpy.__version__, 'pin', v.pinned()['jax'], v.pinned()['numpy'])")
    nb.cells.insert(setup + 1, check)
    second.execute_cell(check, setup + 1)
    loaded = text(check).split()
    print(" ".join(loaded), flush=True)
    if len(loaded) != 6 or loaded[1:3] != loaded[4:6]:
        failures.append(f"second run: the kernel is not on the pin: {text(check)!r}")
    nb.cells.pop(setup + 1)
    if not (site / "google" / "colab" / "widgets-enabled").exists():
        failures.append("the widget manager was not turned on")
    for index in range(setup + 1, len(nb.cells)):
        if nb.cells[index].cell_type == "code":
            second.execute_cell(nb.cells[index], index)
    scored = "".join(text(c) for c in nb.cells if c.cell_type == "code")
    if "Total: 12 / 12 points" not in scored:
        failures.append(f"the solution did not score full marks on the pin: {scored[-600:]!r}")
    if failures:
        print("FAILED:\n  " + "\n  ".join(failures))
        return 1
    print("the setup cell leaves a stand-in Colab kernel on the course's versions: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
