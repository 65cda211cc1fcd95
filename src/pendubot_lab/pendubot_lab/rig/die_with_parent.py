"""Run a command that the kernel signals when the process that started it ends.

    python -I -S die_with_parent.py PARENT_PID SIGNUM COMMAND [ARG...]

Sets this process's parent-death signal (Linux ``PR_SET_PDEATHSIG``) to SIGNUM, checks that
its parent is still PARENT_PID (a parent that ended between the fork and the ``prctl`` would
never send it: the process has been handed to another parent already) and then execs
COMMAND in its place. The pid, the session and the parent-death signal stay across the exec
(but for a set-user-ID program), so COMMAND is signalled however its parent ends, SIGKILL
included, and also while it is still starting. Standard library only, so that it starts in a
few milliseconds with ``-I -S``; `pendubot_lab.rig.launcher.start_child` runs it.

Linux sends the signal when the *thread* that forked this process ends: the parent must
start it from a thread that lives as long as the parent (its main thread).
"""

import ctypes
import os
import sys

#: prctl option of the parent-death signal (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: Exit status when the parent had already gone, or the signal could not be set.
NOT_STARTED = 125
#: Exit status when COMMAND cannot be run (as ``env`` and ``nice`` say it).
NOT_FOUND = 127


def main(argv: list[str]) -> int:
    """Arm the signal, check the parent, exec the command; returns only on failure."""
    if len(argv) < 3:
        print('usage: die_with_parent.py PARENT_PID SIGNUM COMMAND [ARG...]', file=sys.stderr)
        return NOT_STARTED
    parent, signum, command = int(argv[0]), int(argv[1]), argv[2:]
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0:
        print(f'die_with_parent: prctl: {os.strerror(ctypes.get_errno())}', file=sys.stderr)
        return NOT_STARTED
    if os.getppid() != parent:
        return NOT_STARTED  # the parent ended before the signal was armed: start nothing
    try:
        os.execvp(command[0], command)
    except OSError as err:
        print(f'die_with_parent: {command[0]}: {err.strerror}', file=sys.stderr)
    return NOT_FOUND


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
