"""The live-view flags shared by `scripts/train.py` and `scripts/render.py` (`--watch`).

    --watch [PORT]         MuJoCo's web viewer on 127.0.0.1:PORT (default: the first free
                           port from 8080 on, announced); one line gives the URL
    --watch-trial K        which trial to show (train.py; default 0)
    --watch-delay SECONDS  sleep after each control step shown (train.py: 0, training speed;
                           render.py: 0.4, real time)
    --watch-host ADDR      listen on every interface (0.0.0.0, ::, all) instead of this
                           machine only: the viewer has no authentication (a warning says so)

Each flag other than --watch needs --watch (none is silently ignored); a bad value is a
one-line error naming it and what is allowed.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

from rlsnac.cli.arguments import nonneg_float, nonneg_int
from rlsnac.core.errors import UsageError


def port(text: str) -> int:
    """A TCP port 1..65535, or 0 (the first free one from 8080 on)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"port {text!r} is not an integer; expected 1..65535, or 0 for the first free one"
        ) from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(
            f"port {value} is outside 1..65535 (0: the first free one from 8080 on)"
        )
    return value


def add_watch_flags(p: argparse.ArgumentParser, trial: bool, delay: float) -> None:
    """The --watch flags (`trial`: with --watch-trial; `delay`: --watch-delay's default)."""
    p.add_argument(
        "--watch", type=port, nargs="?", const=0, default=None, metavar="PORT",
        help="show the crawler live in a browser (MuJoCo's web viewer on 127.0.0.1; PORT "
        "default: the first free one from 8080); one line gives the URL",
    )  # fmt: skip
    if trial:
        p.add_argument("--watch-trial", type=nonneg_int, default=None, metavar="K",
                       help="with --watch: which trial to show (0)")  # fmt: skip
    p.add_argument(
        "--watch-delay", type=nonneg_float, default=None, metavar="SECONDS",
        help=f"with --watch: sleep after each control step shown ({delay:g}; real time is "
        "0.4); results do not change",
    )  # fmt: skip
    p.add_argument(
        "--watch-host", default=None, metavar="ADDR",
        help="with --watch: 0.0.0.0 / :: / all = every interface (no authentication: anyone "
        "who reaches the port sees the run); default 127.0.0.1, this machine only",
    )  # fmt: skip


@dataclass(frozen=True)
class WatchRequest:
    """The --watch flags, checked, their defaults filled in."""

    port: int
    """The viewer's port (0: the first free one from 8080 on)."""
    trial: int | None
    """The watched trial (None: the command has no --watch-trial)."""
    delay: float
    """Seconds slept after each control step shown."""
    host: str
    """The interface the viewer listens on."""


def watch_request(args: argparse.Namespace, trials: int | None, delay: float):
    """The checked --watch flags (a `WatchRequest`), or None without --watch; UsageError
    (one line) for a flag without --watch, a trial out of range or a host the viewer
    cannot bind. `args` is only read."""
    from rlsnac.sims.live_view import LOOPBACK, check_host

    given = [f for f in ("watch_trial", "watch_delay", "watch_host")
             if getattr(args, f, None) is not None]  # fmt: skip
    if args.watch is None:
        if given:
            flags = ", ".join("--" + f.replace("_", "-") for f in given)
            raise UsageError(f"{flags} {'needs' if len(given) == 1 else 'need'} --watch")
        return None
    trial = getattr(args, "watch_trial", None)
    if trials is not None:
        k = 0 if trial is None else trial
        if not 0 <= k < trials:
            raise UsageError(f"--watch-trial {k} is outside the run's trials 0..{trials - 1}")
        trial = k
    host = LOOPBACK if args.watch_host is None else args.watch_host
    try:
        check_host(host)
    except ValueError as err:
        raise UsageError(f"--watch-host: {err}") from None
    if getattr(args, "backend", "local") != "local":
        raise UsageError("--watch needs --backend local (the watched trial runs on this machine)")
    return WatchRequest(args.watch, trial, delay if args.watch_delay is None else args.watch_delay,
                        host)  # fmt: skip


def check_watch_args(args: argparse.Namespace, trials: int | None, delay: float) -> None:
    """`watch_request`, its values written back into `args` (render.py's flags)."""
    request = watch_request(args, trials, delay)
    if request is not None:
        if trials is not None:
            args.watch_trial = request.trial
        args.watch_delay, args.watch_host = request.delay, request.host


def start_watcher(prog: str, watcher) -> tuple[object | None, int]:
    """Starts `watcher` (a `rlsnac.training.watch.Watcher`) and prints its one line:
    (watcher, 0), or (None, 1) after a one-line error (no viewer parts, port taken)."""
    from rlsnac.sims.live_view import LOOPBACK, ViewUnavailable

    try:
        url = watcher.start()
    except ViewUnavailable as err:
        watcher.close()
        print(f"{prog}: error: --watch: {err}", file=sys.stderr)
        return None, 1
    if watcher.host != LOOPBACK:
        print(
            f"{prog}: warning: --watch-host {watcher.host}: the viewer listens on every "
            "interface, with no authentication: anyone who can reach port "
            f"{watcher.port} sees the run",
            file=sys.stderr,
        )
    where = "this machine only" if watcher.host == LOOPBACK else "every interface"
    print(f"watch: {watcher.label} live at {url} ({where})", flush=True)
    return watcher, 0
