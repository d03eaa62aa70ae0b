"""Helpers shared by the test files: the repository's paths, the scripts as commands, a
random learner stream, waiting for a condition, and the processes of this machine."""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import io
import json
import os
import select
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rlsnac.sims.registry import SIMULATORS

#: The repository (the checkout these tests are in).
ROOT = Path(__file__).resolve().parents[1]
#: The simulators (the registry's); a test that takes the `sim` fixture (tests/conftest.py)
#: runs on each.
SIMS = list(SIMULATORS)


def script(name: str) -> list[str]:
    """The command that runs `scripts/<name>.py` with this interpreter."""
    return [sys.executable, str(ROOT / "scripts" / f"{name}.py")]


def warm_kernels(algo: str, kinematic: bool) -> dict:
    """Compiles, or loads from numba's cache, the kernels of a run of `algo` (a registered
    lock-step learner), through the compiled kinematic loop or step by step (`warm_up`)."""
    from rlsnac.learners.registry import LEARNERS
    from rlsnac.training import kinematic_loop

    entry = LEARNERS[algo]
    return kinematic_loop.warm_up(lambda n: entry.learner(entry.config(), n), kinematic=kinematic)


# --- script processes forked from a fork server (tests/_script_server.py) --------------


class ScriptServer:
    """tests/_script_server.py for the package at `root` (PYTHONPATH), started on first
    use, stopped at exit. Every script it forks runs in its environment `env` (default:
    this process's when this module was imported, PYTHONPATH = `root`): a fork keeps what
    the server read at import, so a test that needs another environment starts a real
    process."""

    def __init__(self, root: Path = ROOT, env: dict[str, str] | None = None) -> None:
        self.root = Path(root)
        self.env = dict(env if env is not None else {**os.environ, "PYTHONPATH": str(root)})
        self._proc: subprocess.Popen | None = None
        self._path = ""

    def _address(self) -> str:
        if self._proc is None or self._proc.poll() is not None:
            folder = tempfile.mkdtemp(prefix="rlsnac-ss-", dir="/tmp")  # short: socket paths
            self._path = os.path.join(folder, "s")
            self._proc = subprocess.Popen(
                [sys.executable, str(ROOT / "tests" / "_script_server.py"), self._path],
                cwd=self.root, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            line = self._proc.stdout.readline()
            assert line == "ready\n", f"the script server did not start: {line!r}"
            atexit.register(self.stop)
        return self._path

    def stop(self) -> None:
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._proc = None
        if self._path:
            shutil.rmtree(os.path.dirname(self._path), ignore_errors=True)
            self._path = ""

    def start(self, argv: list[str], cwd, stdin, stdout, stderr,
              new_session: bool = False) -> tuple[socket.socket, int]:  # fmt: skip
        """Forks `argv` (the script's path, then its arguments) with these standard
        streams (file descriptors); returns the connection that reports its exit, its pid."""
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        conn.connect(self._address())
        request = {"argv": [str(a) for a in argv], "cwd": str(cwd), "env": self.env,
                   "new_session": new_session}  # fmt: skip
        socket.send_fds(conn, [json.dumps(request).encode()], [stdin, stdout, stderr])
        return conn, int(_read_line(conn))


def _read_line(conn: socket.socket) -> str:
    data = b""
    while not data.endswith(b"\n"):
        chunk = conn.recv(64)
        if not chunk:
            raise ConnectionError("the script server closed the connection")
        data += chunk
    return data.decode().strip()


SCRIPT_SERVER = ScriptServer()


class ScriptProcess:
    """`python scripts/<name>.py ARGS` forked from a `ScriptServer` (a real process of its
    own, not this one's child), with the part of `subprocess.Popen`'s interface the tests
    use: pid, returncode, stdout/stderr (text, when PIPE), poll, wait, communicate,
    send_signal, kill."""

    def __init__(self, name: str, *args: str, cwd=None, stdout=None, stderr=None,
                 start_new_session: bool = False, server: ScriptServer | None = None):  # fmt: skip
        server = server or SCRIPT_SERVER
        cwd = cwd or server.root
        ends, ours = [], []
        for want, std in ((stdout, 1), (stderr, 2)):
            if want == subprocess.PIPE:
                r, w = os.pipe()
                ends.append(w)
                ours.append(os.fdopen(r, "r"))
            elif want == subprocess.DEVNULL:
                ends.append(os.open(os.devnull, os.O_WRONLY))
                ours.append(None)
            else:
                ends.append(os.dup(std))
                ours.append(None)
        stdin = os.open(os.devnull, os.O_RDONLY)
        try:
            self._conn, self.pid = server.start(
                [server.root / "scripts" / f"{name}.py", *args],
                cwd,
                stdin,
                *ends,
                new_session=start_new_session,
            )
        finally:
            for fd in (stdin, *ends):
                os.close(fd)
        self.args = [name, *args]
        self.stdout, self.stderr = ours
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            ready, _, _ = select.select([self._conn], [], [], 0)
            if ready:
                self._done()
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            ready, _, _ = select.select([self._conn], [], [], timeout)
            if not ready:
                raise subprocess.TimeoutExpired(self.args, timeout)
            self._done()
        return self.returncode

    def _done(self) -> None:
        self.returncode = int(_read_line(self._conn))
        self._conn.close()

    def communicate(self, timeout: float | None = None) -> tuple[str | None, str | None]:
        """Reads stdout and stderr to their ends, then waits (as Popen.communicate)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        streams = [f for f in (self.stdout, self.stderr) if f is not None]
        text = {id(f): [] for f in streams}
        with selectors.DefaultSelector() as sel:
            for f in streams:
                sel.register(f, selectors.EVENT_READ)
            while sel.get_map():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise subprocess.TimeoutExpired(self.args, timeout)
                for key, _ in sel.select(left):
                    chunk = os.read(key.fileobj.fileno(), 1 << 16)
                    if chunk:
                        text[id(key.fileobj)].append(chunk)
                    else:
                        sel.unregister(key.fileobj)
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        self.wait(left)
        out = [b"".join(text[id(f)]).decode() if f is not None else None
               for f in (self.stdout, self.stderr)]  # fmt: skip
        for f in streams:
            f.close()
        return out[0], out[1]

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def run_script(name: str, *args: str, cwd=None, timeout: float = 300,
               server: ScriptServer | None = None) -> subprocess.CompletedProcess:  # fmt: skip
    """`ScriptProcess` run to its end, as `subprocess.run(..., capture_output=True)`."""
    proc = ScriptProcess(name, *args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         server=server)  # fmt: skip
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
    return subprocess.CompletedProcess([name, *args], proc.returncode, out, err)


def run_main(main: Callable[[list[str]], int], *argv: str) -> subprocess.CompletedProcess:
    """A command's `*_main(argv)` in this process, as `subprocess.run` would report the script
    (returncode, stdout, stderr): for tests of what a command does, not of its process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exit_:  # argparse's usage errors
            code = exit_.code if isinstance(exit_.code, int) else 1
    return subprocess.CompletedProcess(list(argv), code, out.getvalue(), err.getvalue())


def env_with(**extra: str) -> dict[str, str]:
    """This process's environment with PYTHONPATH = the repository, and `extra`."""
    return {**os.environ, "PYTHONPATH": str(ROOT), **extra}


def mujoco_or_skip() -> None:
    """Skips only if MuJoCo/dm_control cannot be imported; any other failure fails the test."""
    try:
        import dm_control  # noqa: F401
        import mujoco  # noqa: F401
    except ImportError as err:
        pytest.skip(f"MuJoCo/dm_control cannot be imported: {err}")


def rollout(env, actions, seed=None):
    """Reset (re-seeding if `seed`), apply `actions`; (observations incl. the first, rewards)."""
    ts = env.reset() if seed is None else env.reset(seed=seed)
    obs, rewards = [ts.observation["joint_angles"]], []
    for a in actions:
        ts = env.step(a)
        obs.append(ts.observation["joint_angles"])
        rewards.append(ts.reward)
    return np.array(obs), np.array(rewards)


def random_stream(rng, n, steps):
    """A random learner stream for `n` trials: states (steps + 1, n, 3) with the bias
    feature 1, rewards (steps, n), the uniforms the policy draws its actions from."""
    x = rng.uniform(-1, 1, size=(steps + 1, n, 2))
    s = np.concatenate([x, np.ones((steps + 1, n, 1))], axis=-1)
    r = rng.normal(1.0, 2.0, size=(steps, n))
    u = rng.random((steps, n, 2))
    return s, r, u


def wait_until(
    cond: Callable[[], object],
    what: str,
    timeout: float = 120.0,
    *,
    proc: subprocess.Popen | None = None,
    alive: Callable[[], bool] | None = None,
    why: Callable[[], object] = lambda: "",
    interval: float = 0.05,
    fail: bool = True,
):
    """Polls `cond()` every `interval` s and returns its first true value.

    Fails (AssertionError) when `proc` ends first (with its stderr), when `alive()` turns
    false first (with `why()`), or after `timeout` s (killing `proc`). With fail=False it
    returns `cond()`'s last value at the deadline instead of failing."""
    t0 = time.time()
    while not (value := cond()):
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"run ended before {what}: {proc.stderr.read()}")
        if alive is not None and not alive():
            raise AssertionError(f"stopped before {what}: {why()}")
        if time.time() - t0 > timeout:
            if not fail:
                return value
            if proc is not None:
                proc.kill()
            raise AssertionError(f"no {what} after {timeout} s: {why()}")
        time.sleep(interval)
    return value


# --- processes, from /proc ---------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Proc:
    pid: int
    ppid: int
    state: str  # "Z": a zombie (dead, not yet reaped)
    argv: tuple[str, ...]

    @property
    def cmdline(self) -> str:
        return " ".join(self.argv)


def _read(pid: int) -> Proc | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        state, ppid = stat.rsplit(")", 1)[1].split()[:2]
        return Proc(pid, int(ppid), state, tuple(argv.rstrip("\0").split("\0")) if argv else ())
    except (OSError, IndexError, ValueError):  # gone meanwhile
        return None


def _holds_a_file_under(entry: Path, folder: str) -> bool:
    try:
        fds = list((entry / "fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(fd).startswith(f"{folder}/"):
                return True
        except OSError:  # closed meanwhile
            continue
    return False


def processes(
    *,
    parent: int | None = None,
    cmdline_starts: str | None = None,
    environ: str | None = None,
    open_under: str | None = None,
) -> list[Proc]:
    """This machine's processes (a /proc scan, in pid order): those whose parent is
    `parent`, whose command line starts with `cmdline_starts`, whose environment holds the
    entry `environ` ("NAME=value"), that hold a file under the folder `open_under` open;
    every one of the filters given."""
    out = []
    for entry in sorted((p for p in Path("/proc").iterdir() if p.name.isdigit()),
                        key=lambda p: int(p.name)):  # fmt: skip
        p = _read(int(entry.name))
        if p is None or (parent is not None and p.ppid != parent):
            continue
        if cmdline_starts is not None and not p.cmdline.startswith(cmdline_starts):
            continue
        if environ is not None:
            try:
                if environ.encode() not in (entry / "environ").read_bytes().split(b"\0"):
                    continue
            except OSError:
                continue
        if open_under is not None and not _holds_a_file_under(entry, open_under):
            continue
        out.append(p)
    return out


def alive(pid: int) -> bool:
    """Whether process `pid` exists and is not a zombie."""
    p = _read(pid)
    return p is not None and p.state != "Z"


# --- a real Ray cluster of `ray start` processes ---------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sigkill(pids) -> None:
    """SIGKILLs each of `pids` that is still there."""
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def pids_holding(needle: str) -> list[int]:
    """The processes whose command line holds `needle`."""
    return [p.pid for p in processes() if needle in p.cmdline]


#: Ray settings for test clusters: a killed node is declared dead after 3 refused health
#: checks 1 s apart (Ray's default: 5, 3 s apart), so a test of a lost node waits ~3 s, not
#: ~15 s. A live but loaded node still has Ray's 10 s timeout to answer each check.
RAY_FAST_NODE_DEATH = {"health_check_period_ms": 1000, "health_check_failure_threshold": 3}


@dataclasses.dataclass(frozen=True)
class RayTestCluster:
    """A `ray start` cluster on this machine, unpacked as (address, temp folder)."""

    address: str
    temp: str
    env: dict

    def __iter__(self):
        return iter((self.address, self.temp))

    def raylets(self, head: bool = True) -> list[int]:
        """The raylets of its nodes; `head` False: all but the head's (started --head)."""
        ours = [p for p in processes() if p.argv and p.argv[0].endswith("/raylet")
                and f"{self.temp}/" in p.cmdline]  # fmt: skip
        return [p.pid for p in ours if head or " --head" not in p.cmdline]

    def add_node(self, cpus: int = 1) -> None:
        """One more node (`ray start --address`), registered when this returns."""
        subprocess.run([sys.executable, "-m", "ray.scripts.scripts", "start",
                        f"--num-cpus={cpus}", f"--address={self.address}"],
                       check=True, capture_output=True, env=self.env, timeout=120)  # fmt: skip


@contextlib.contextmanager
def ray_start_cluster(nodes: int = 2, cpus: int = 1, env: dict | None = None):
    """A head node and `nodes - 1` more, `cpus` CPUs each, started with `ray start`
    (`RayTestCluster`); at exit every process of this cluster (and only those: they are
    found by its temp folder: in their command lines or their open files) is killed."""
    temp = tempfile.mkdtemp(prefix="rr", dir="/tmp")  # short: Ray's socket paths are bounded
    port = free_port()
    env = {**(os.environ if env is None else env), "RAY_USAGE_STATS_ENABLED": "0",
           **{f"RAY_{k}": str(v) for k, v in RAY_FAST_NODE_DEATH.items()}}  # fmt: skip
    cluster = RayTestCluster(f"127.0.0.1:{port}", temp, env)
    try:
        subprocess.run([sys.executable, "-m", "ray.scripts.scripts", "start",
                        f"--num-cpus={cpus}", "--head", f"--port={port}", f"--temp-dir={temp}",
                        "--include-dashboard=false"],
                       check=True, capture_output=True, env=env, timeout=120)  # fmt: skip
        for _ in range(nodes - 1):
            cluster.add_node(cpus)
        yield cluster
    finally:

        def ours() -> set[int]:
            # Ray's agents name neither the folder nor the port in their command lines (nor
            # inherit the environment): they are found by the log files they hold open there.
            held = {p.pid for p in processes(open_under=temp)}
            return (set(pids_holding(temp)) | held) - {os.getpid()}

        sigkill(ours())
        wait_until(lambda: not ours(), "the test cluster's processes to end", 30)
