"""The student's side of the grading wall: what runs inside the sandboxed kernel.

``raytrace grade`` runs each submission in a kernel that sees a *held-back* copy of the library
(``grading/view.py`` builds it): the functions the exercise asks the student to write are
replaced by stand-ins that raise, and the grading package is only this folder plus no-op check
cells. Nothing here holds an answer or decides a point:

* ``plain``: the codec for values crossing the wall (tagged JSON, checked piece by piece);
* ``execute``: run the student's function as a request says (call, vmap, jit) and encode the
  result;
* ``serve``: the kernel's side door, one request file in, one reply file out;
* ``worker``: runs the notebook's cells in the kernel, then relays the grader's requests;
* ``limits``: the resource limits the worker sets on itself and the kernel it starts.

Everything in this folder is as untrusted as the notebook: the grader believes none of it and
computes every score in its own process.
"""
