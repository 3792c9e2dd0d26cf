"""Run a command as root in a stand-in for Gradescope's container: ``python container.py CMD...``.

Docker's default seccomp profile refuses new user namespaces and its default capabilities leave
out ``CAP_SYS_ADMIN``, so neither bwrap nor ``unshare`` can make a sandbox there, while the
grader still runs as root. This makes the same conditions on a Linux machine where the test
suite runs as root: a user namespace that maps user ids 0-65535 onto the same host ids (so
root is root, and user 64000 is an ordinary user), in which new user namespaces are refused
(``/proc/sys/user/max_user_namespaces`` = 0) and ``CAP_SYS_ADMIN`` is gone from the bounding
set. Exits with the command's status; 125 when the stand-in cannot be made here.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import sys

CLONE_NEWUSER = 0x10000000


def main(argv: list[str]) -> int:
    ready_r, ready_w = os.pipe()
    mapped_r, mapped_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(ready_r)
        os.close(mapped_w)
        if ctypes.CDLL(None, use_errno=True).unshare(CLONE_NEWUSER) != 0:
            os._exit(125)
        os.write(ready_w, b"x")
        if os.read(mapped_r, 1) != b"x":
            os._exit(125)
        try:
            with open("/proc/sys/user/max_user_namespaces", "w") as f:
                f.write("0\n")
        except OSError:
            os._exit(125)
        setpriv = shutil.which("setpriv") or "/usr/bin/setpriv"
        os.execv(setpriv, [setpriv, "--bounding-set=-sys_admin", "--", *argv])
    os.close(ready_w)
    os.close(mapped_r)
    if os.read(ready_r, 1) != b"x":
        os.waitpid(pid, 0)
        return 125
    try:
        for name in ("uid_map", "gid_map"):
            with open(f"/proc/{pid}/{name}", "w") as f:
                f.write("0 0 65536\n")
        os.write(mapped_w, b"x")
    except OSError:
        os.write(mapped_w, b"n")
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
