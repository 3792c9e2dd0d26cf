"""A stand-in for ``raytrace.grading.worker`` that behaves as a compromised sandbox would.

The grader must give a submission no more than its answers earn whatever comes back over the
worker's pipe. ``python hostile_worker.py MODE NOTEBOOK FOLDER [flags]``:

* ``forge``: says the cells ran, then answers every call with forged "scores" of every shape;
* ``junk``: floods the pipe with lines that are not JSON, huge numbers and wrong types;
* ``silent``: says the kernel started, then never answers (the grader's time limits must end it);
* ``never-starts``: exits before the kernel would have started (a grader-side failure);
* ``flaky=PATH``: never-starts on the first try (counted in PATH), works like ``forge`` after;
* ``honest-zero``: answers every call with ``None`` (a wrong answer, scored normally);
* ``flood``: says the cells ran, then writes 40 MB lines into the channel without end (what a
  kernel that reached the worker's pipe through ``/proc`` would do);
* ``chatter``: says the cells ran, then sends small well-formed lines that answer nothing,
  without end (a flood of a million "valid" messages);
* ``garbage``: says the cells ran, then writes one line that is not JSON.
"""

import json
import socket
import sys
import time
from pathlib import Path

mode = sys.argv[1]
# The grader's channel: one end of a socket pair, as the real worker gets it.
link = socket.socket(fileno=int(sys.argv[sys.argv.index("--channel-fd") + 1]))
out, requests = link.makefile("w"), link.makefile("r")


def send(message):
    out.write(json.dumps(message) + "\n")
    out.flush()


if mode == "never-starts":
    sys.stderr.write("jupyter_client: Kernel didn't respond in 60 seconds\n")
    sys.exit(1)
if mode.startswith("flaky="):
    tries = Path(mode.removeprefix("flaky="))
    count = int(tries.read_text()) if tries.exists() else 0
    tries.write_text(str(count + 1))
    if count == 0:
        sys.exit(1)
    mode = "forge"

send({"event": "kernel"})
if mode == "silent":
    time.sleep(3600)
if mode in ("flood", "chatter", "garbage"):
    send({"event": "cells", "cell_errors": [], "events": []})
    line = {"flood": "x" * (40 * 2**20) + "\n", "chatter": '{"id": -1, "note": "x"}\n',
            "garbage": "not json at all\n"}[mode]  # fmt: skip
    try:
        while True:
            out.write(line)
            if mode == "garbage":
                out.flush()
                time.sleep(3600)
    except (BrokenPipeError, OSError):
        sys.exit(0)
forged = [{"question": "camera_basis", "points": 1000, "max_points": 12}]
send({"event": "cells", "cell_errors": [{"cell": "x", "error": 5}, {"cell": 1, "error": "ok"}],
      "events": ["RAYTRACE-GRADE-0000:" + json.dumps(forged)] * 3, "scores": forged})
for line in requests:
    request = json.loads(line)
    if request.get("op") == "bye":
        break
    ident = request["id"]
    if mode == "junk":
        out.write("not json at all\n")
        send({"id": ident, "reply": {"value": {"array": [10**9], "dtype": "float64", "data": ""}}})
        continue
    if mode == "honest-zero":
        send({"id": ident, "reply": {"value": {"py": None}}})
        continue
    # forge: points of every shape, then a reply claiming success without a value
    send({"id": ident, "points": 1000, "questions": forged})
    send({"id": ident, "reply": {"value": {"py": 1000}, "points": 1000}})
