"""rt.interactive (``live``): sliders move the camera, a slider never recompiles, the picture refines."""

import jax
import numpy as np
import pytest

import raytrace as rt
from raytrace.batch import Orbit
from raytrace.live import SLIDERS, Viewer, interactive


class CompileCounter:
    """Counts XLA backend compilations while active (in-memory cache hits are not counted)."""

    def __enter__(self):
        self.count = 0

        def listener(event, duration, **kwargs):
            if event == "/jax/core/compile/backend_compile_duration":
                self.count += 1

        self._listener = listener
        jax.monitoring.register_event_duration_secs_listener(listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)


SCENE = rt.builtin_scene("lesson_camera")


def test_moving_any_slider_never_recompiles():
    with CompileCounter() as first:
        ui = interactive(SCENE, width=24, max_depth=4, max_spp=4, background=False)
    assert first.count >= 1  # the counter sees compilations
    pictures = [bytes(ui.picture.value)]
    moves = {"orbit": 40.0, "elevation": 15.0, "distance": 6.0, "vfov": 35.0,
             "defocus_angle": 3.0, "focus_dist": 2.5}  # fmt: skip
    assert set(moves) == set(SLIDERS) == set(ui.sliders)
    with CompileCounter() as later:
        for name, value in moves.items():
            ui.sliders[name].value = value
            pictures.append(bytes(ui.picture.value))
        ui.sliders["defocus_angle"].value = 0.0  # back to a pinhole: still no recompile
        ui.refine()
        ui.refine()
    assert later.count == 0
    assert len(set(pictures)) == len(pictures)  # every move changed the picture
    assert ui.viewer.spp == 3
    assert "fps" in ui.label.value and "3 spp" in ui.label.value


class FakeShell:
    """IPython's ``events`` as far as the viewer uses them: who listens to cells starting/ending."""

    def __init__(self):
        self.listeners = {}
        self.events = self

    def register(self, event, callback):
        self.listeners.setdefault(event, []).append(callback)

    def trigger(self, event):
        for callback in self.listeners.get(event, ()):
            callback(None)


def _wait_for(condition, seconds=60.0):
    import time

    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.05)
    return condition()


def test_refining_waits_while_a_cell_runs_and_starts_again_after_a_move(monkeypatch):
    """The viewer refines on its own thread only while no notebook cell runs: a student's check
    cell gets the CPU. It stops at max_spp, and a slider move starts it again."""
    import sys
    import time

    module = sys.modules["raytrace.live"]
    shell = FakeShell()
    monkeypatch.setattr(module, "_shell", lambda: shell)
    ui = interactive(SCENE, width=16, max_depth=2, max_spp=3)
    shell.trigger("pre_run_cell")  # the next cell starts (a check cell)
    spp = ui.viewer.spp
    time.sleep(1.0)
    assert ui.viewer.spp == spp  # nothing refined while the cell ran
    shell.trigger("post_run_cell")
    assert _wait_for(lambda: ui.viewer.spp == 3 and ui._refining is None)
    ui.sliders["vfov"].value = 50.0  # a new picture: refined again, up to max_spp
    assert _wait_for(lambda: ui.viewer.spp == 3 and ui._refining is None)
    assert "3 spp" in ui.label.value


def _lookfrom(orbit, view):
    return orbit.lookfrom(view.orbit, view.elevation, view.distance)


def test_the_start_view_is_the_scene_camera():
    viewer = Viewer(SCENE, width=16)
    # Bit for bit: the slider's orbit is batch.Orbit, whose own view is the scene's lookfrom.
    np.testing.assert_array_equal(_lookfrom(viewer.orbit, viewer.view), SCENE.camera.lookfrom)
    view = viewer.view
    # A half turn puts the camera opposite, at the same height and distance.
    turned = _lookfrom(Orbit(SCENE.camera), type(view)(180.0, *list(vars(view).values())[1:]))
    lookat, axis = np.asarray(SCENE.camera.lookat), np.array([0.0, 1.0, 0.0])
    before, after = np.asarray(SCENE.camera.lookfrom) - lookat, turned - lookat
    np.testing.assert_allclose(after @ axis, before @ axis, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(after), np.linalg.norm(before))
    np.testing.assert_allclose(after - (after @ axis) * axis, -(before - (before @ axis) * axis),
                               atol=1e-12)  # fmt: skip


def test_refining_averages_independent_samples():
    viewer = Viewer(rt.builtin_scene("white_furnace"), width=12, max_depth=20)
    first = viewer.preview()
    for _ in range(7):
        viewer.refine()
    assert viewer.spp == 8
    assert not np.array_equal(first, viewer.image)
    # Every ball pixel converges to the albedo 0.5; averaging 8 passes shrinks the spread.
    ball = first[5:7, 5:7]
    assert np.all(np.abs(viewer.image[5:7, 5:7] - 0.5) < 0.2)
    assert np.abs(viewer.image[5:7, 5:7] - 0.5).mean() < np.abs(ball - 0.5).mean() + 1e-6


def test_bad_slider_names_and_values_are_refused():
    viewer = Viewer(SCENE, width=8)
    with pytest.raises(ValueError, match="zoom"):
        viewer.set(zoom=2.0)
    with pytest.raises(ValueError, match="vfov"):
        viewer.set(vfov=float("nan"))
    with pytest.raises(ValueError, match="width"):
        Viewer(SCENE, width=0)


# --- progress in notebooks --------------------------------------------------------------------


def test_render_progress_true_writes_todays_line_outside_a_notebook(key, capsys):
    scene = rt.builtin_scene("white_furnace").with_camera(image_width=8)
    rt.render(None, scene, key, 2, 3, progress=True)
    err = capsys.readouterr().err
    assert "render: 128/128 samples (100%)" in err


def test_in_a_notebook_progress_is_a_tqdm_bar(monkeypatch):
    import sys
    import types

    from raytrace import progress
    from raytrace.wavefront import Progress

    class ZMQInteractiveShell:  # what a Jupyter kernel's get_ipython() returns
        pass

    fake = types.SimpleNamespace(get_ipython=ZMQInteractiveShell)
    monkeypatch.setitem(sys.modules, "IPython", fake)
    assert progress.in_notebook()
    bar = progress.resolve(True)
    assert isinstance(bar, progress.NotebookBar)
    for done, seconds in ((100, 0.5), (300, 1.0), (400, 1.5)):
        bar(Progress(done, 400, 3 * done, seconds))
    assert bar.bar.n == 400 and bar.bar.total == 400
    assert "rays/s" in str(bar.bar.postfix)
    monkeypatch.delitem(sys.modules, "IPython")
    assert isinstance(progress.resolve(True), progress.TerminalLine)
    assert progress.resolve(False) is None
    with pytest.raises(TypeError, match="progress"):
        progress.resolve("yes")
