"""What a run needs of the machine, checked before anything is written.

A run that cannot fit is refused in one line naming the need and what is available,
before a run directory exists, instead of failing hours later in numpy's allocator, the
kernel's OOM killer or a full disk. The estimate counts what grows with the run:

* memory, with a run directory (the rewards stream to disk): each unit's buffer of the
  rewards since its last checkpoint, at most `checkpoints.chunk_steps` steps (64 MB a unit),
  the per-trial state (learner, simulator, random-stream blocks), and one MuJoCo
  environment per trial of a simulator without a compiled loop. The result's rewards are
  a memory map of rewards.npy, so nothing grows with the steps. Units: one for a
  simulator with a compiled loop, else (at most) one per trial.
* memory, without one (`train(config)` in memory, or a learner that owns its env loop):
  the rewards, (trials, steps) float64, held once by the units and once by the
  collected result (a third copy in flight when a pool worker sends its unit back), and
  the MuJoCo environments;
* disk: rewards.npy, the checkpoints' reward chunks (each written once) and the small
  files beside them (config, summary, policy, learner state).

What the machine has: the smallest of the available memory (`MemAvailable`), the
cgroup's memory limit less its use, and the address-space limit (`ulimit -v`) less this
process's size; the free space of the file system the run directory goes to.
"""

from __future__ import annotations

import resource
import shutil
from dataclasses import dataclass
from pathlib import Path

from rlsnac.core.errors import UsageError
from rlsnac.sims.registry import simulator_entry
from rlsnac.training.checkpoints import chunk_steps

#: Bytes of one MuJoCo crawler environment (model, data, dm_control task), rounded up.
ENV_BYTES = 8 * 2**20
#: Bytes of the files beside the rewards: config, summary, policy, learner state.
FILES_BYTES = 4 * 2**20
#: Bytes of one trial's state in a unit (learner, simulator, the two 1024-step blocks of
#: uniforms: 32 kB), rounded up.
TRIAL_BYTES = 64 * 2**10


@dataclass(frozen=True)
class Needs:
    memory: int
    """Bytes of memory the run holds at its peak."""
    disk: int
    """Bytes the run directory holds at the end (checkpoints included)."""


def run_needs(
    trials: int, steps: int, sim: str, checkpoints: bool = True, streamed: bool | None = None
) -> Needs:
    """The estimate of the module docstring for `trials` x `steps` on `sim`.

    `checkpoints`: there is a run directory; `streamed` (default: the same): its rewards
    stream to disk (False for a learner that owns its env loop and keeps them in memory).
    """
    trials, steps = int(trials), int(steps)
    streamed = checkpoints if streamed is None else streamed
    rewards = 8 * trials * steps
    compiled = simulator_entry(sim).compiled_loop
    envs = 0 if compiled else ENV_BYTES * trials
    disk = rewards * (2 if checkpoints else 1) + FILES_BYTES
    if not streamed:
        return Needs(memory=3 * rewards + envs, disk=disk)
    units = [trials] if compiled else [1] * trials
    buffers = sum(8 * n * min(steps, chunk_steps(n)) for n in units)
    return Needs(memory=buffers + TRIAL_BYTES * trials + envs, disk=disk)


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _cgroup_available() -> int | None:
    root = Path("/sys/fs/cgroup")
    try:
        limit = (root / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int((root / "memory.current").read_text()))
    except (OSError, ValueError):
        return None


def _address_space_available() -> int | None:
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status") as f:
            size = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    except (OSError, StopIteration):
        size = 0
    return max(0, soft - size)


def memory_available() -> int | None:
    """Bytes this process can still allocate (None: unknown here)."""
    known = [
        v
        for v in (_meminfo_available(), _cgroup_available(), _address_space_available())
        if v is not None
    ]
    return min(known) if known else None


def disk_available(path: str | Path) -> int | None:
    """Free bytes on the file system `path` is (or would be created) on."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    raise AssertionError  # pragma: no cover


def check_fits(
    trials: int,
    steps: int,
    sim: str,
    out: str | Path | None,
    *,
    already_written: int = 0,
    streamed: bool | None = None,
) -> None:
    """UsageError (one line) when the run cannot fit in this machine's memory or disk.

    `already_written`: bytes of the run directory that a resume keeps (not needed again);
    `streamed`: see `run_needs` (default: whether there is a run directory `out`).
    """
    need = run_needs(trials, steps, sim, checkpoints=out is not None, streamed=streamed)
    what = f"{trials} trials x {steps:,} steps on {sim}"
    mem = memory_available()
    if mem is not None and need.memory > mem:
        raise UsageError(
            f"{what} needs about {_size(need.memory)} of memory; {_size(mem)} is available"
        )
    if out is None:
        return
    free = disk_available(out)
    disk = max(0, need.disk - int(already_written))
    if free is not None and disk > free:
        raise UsageError(
            f"{what} needs about {_size(disk)} of disk in {out}; {_size(free)} is free there"
        )
