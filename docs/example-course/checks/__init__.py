"""The checks of this course's own exercises, registered once: each module named here holds one
exercise's questions (``EXERCISE``, ``QUESTIONS``, ``ANSWERS``), as the package's
``raytrace/grading/ex0N_*.py`` do. ``raytrace grade --exercises DIR`` and ``raytrace exercises
--exercises DIR`` read this list; a student's check cells find it from the notebook's folder."""

MODULES = ("ex08_aim_the_camera",)
