"""A fork server for the tests' script processes: `python tests/_script_server.py SOCKET`.

Each of the suite's many `scripts/*.py` processes would spend about a second of CPU
starting (the interpreter, the package's imports, numba's first kernel load) before doing
a few hundred milliseconds of work. This server pays that once: it imports the command
line, loads the default learner's kernels, then forks one child per request, which runs the
script as `python scripts/<name>.py ARGV` would (`__main__`, sys.argv, sys.path[0], the
working directory, the environment, the standard streams it was sent) and exits through
the interpreter's normal shutdown. The child is a real process of its own: it can be
signalled and killed, its exit status is reported as `subprocess.Popen` would report it,
and its own children (a run's pool workers) are its own.

What a fork cannot show is a process's start: anything read when a module is imported
comes from the server's environment, so every child runs in the server's own environment
(`tests/_helpers.py` offers no other), and tests of start-up itself use real processes.

Protocol (a Unix socket, one connection a child): the client sends a JSON request
{"argv", "cwd", "env", "new_session"} with three file descriptors (stdin, stdout, stderr);
the server answers "<pid>\\n" once forked and "<exit code>\\n" once the child is reaped.
"""

from __future__ import annotations

import gc
import json
import os
import runpy
import selectors
import signal
import socket
import sys


class _Child(BaseException):
    """Unwinds a forked child out of the server loop (closing the server's sockets on the
    way) to the top level, where it runs its script."""

    def __init__(self, request: dict) -> None:
        self.request = request


def _preload() -> None:
    """What every script's process would load first: the command line and numba (its
    first kernel load starts its compiler target, ~0.5 s)."""
    from _helpers import warm_kernels  # this file's folder is sys.path[0]

    import rlsnac.cli  # noqa: F401 - every command's main
    from rlsnac.cli.train import train_parser
    from rlsnac.training.run_config import TrainConfig

    warm_kernels(TrainConfig.algo, kinematic=True)  # the default learner
    train_parser()  # its help texts are read from the learners' sources, once


def serve(path: str) -> None:
    _preload()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # a handler, so the wakeup fd is written
    children: dict[int, socket.socket] = {}
    # The preloaded objects out of the collector's reach: its passes would otherwise touch
    # (and so copy) every page of them in each child.
    gc.collect()
    gc.freeze()
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    with listener, selectors.DefaultSelector() as sel:
        sel.register(listener, selectors.EVENT_READ)
        sel.register(wake_r, selectors.EVENT_READ)
        while True:
            for key, _ in sel.select():
                if key.fileobj is listener:
                    conn, _ = listener.accept()
                    msg, fds, _, _ = socket.recv_fds(conn, 1 << 20, 3)
                    request = json.loads(msg.decode())
                    sys.stdout.flush()
                    sys.stderr.flush()
                    pid = os.fork()
                    if pid == 0:
                        signal.set_wakeup_fd(-1)
                        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                        os.close(wake_r)
                        os.close(wake_w)
                        for c in children.values():
                            c.close()
                        conn.close()
                        for fd, std in zip(fds, (0, 1, 2), strict=True):
                            os.dup2(fd, std)
                            os.close(fd)
                        raise _Child(request)
                    for fd in fds:
                        os.close(fd)
                    conn.sendall(f"{pid}\n".encode())
                    children[pid] = conn
                else:
                    os.read(wake_r, 4096)
                    _reap(children)


def _reap(children: dict[int, socket.socket]) -> None:
    while children:
        pid, status = os.waitpid(-1, os.WNOHANG)
        if pid == 0:
            return
        conn = children.pop(pid, None)
        if conn is not None:
            try:
                conn.sendall(f"{os.waitstatus_to_exitcode(status)}\n".encode())
            except OSError:
                pass  # the client is gone
            conn.close()


def _run(request: dict) -> None:
    """The child: the script as `python SCRIPT ARGS` runs it."""
    if request.get("new_session"):
        os.setsid()
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    script = request["argv"][0]
    sys.argv = list(request["argv"])
    sys.path[0] = os.path.dirname(os.path.abspath(script))
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    try:
        serve(sys.argv[1])
    except _Child as child:
        _run(child.request)
