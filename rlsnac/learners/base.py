"""What every learner of the package is: N independent trials, each a flat row of state.

A learner keeps the state of all its trials in one C-contiguous float64 array
`state` (N, D) whose row k starts with trial k's policy parameters theta (2 x F:
F = 3 for the paper's logistic policy over s = [x1, x2, 1], more for a policy over
richer features of s); the rest of the row is the learner's own (critic, trace, ...).
Named views into it (`layout`) give the maths readable names. Its step is written
once, for one trial, as three compiled functions of fixed signature:

    act(state_k, cfg, s_t, u_t, a_t, prob_t)       a_t ~ pi(. | s_t) from uniforms u_t;
                                                   prob_t[i] = pi(a_i = +1 | s_t)
    step(state_k, cfg, s_t, a_t, prob_t, r_t, s_tp1, first)   in place on state_k
    healthy(state_k, cfg, limit) -> bool  finite and |x| <= limit where it matters

`cfg` is the learner's constants as a float64 array. `act` defaults to the paper's
logistic policy over s with theta (2, 3) (`logistic_act`). All are `numba.cfunc`s,
declared with `row_kernel`: each is compiled (or loaded from numba's on-disk cache) when
a run first needs it, not when the registry imports every learner, so a run pays only
for its own learner's kernels. The batch loop here (MuJoCo's step-by-step path) and the
compiled kinematic loop (`rlsnac.training.kinematic_loop`) take them as first-class
function arguments, so one compiled loop serves every learner and is cached on disk
once (a loop specialised per learner function would not be cached by numba, and
recompiling it would cost each process about a second).

`Learner` is the Protocol the trainer relies on; `RowLearner` implements it for
learners written this way. A learner that is not (say, a wrapper of another
library) implements the Protocol itself and simply runs step by step.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
from numba import cfunc, njit, types
from numba.core.ccallback import CFunc

from rlsnac.core.robot import NUM_JOINTS, STATE_DIM
from rlsnac.learners import logistic_policy

_ROW = types.float64[::1]
#: The signature of a learner's row step: (state_k, cfg, s_t, a_t, prob_t, r_t, s_tp1, first).
STEP_SIGNATURE = types.void(_ROW, _ROW, _ROW, _ROW, _ROW, types.float64, _ROW, types.boolean)
#: The signature of a learner's row health check: (state_k, cfg, limit) -> ok.
HEALTHY_SIGNATURE = types.boolean(_ROW, _ROW, types.float64)
#: The signature of a learner's policy: (state_k, cfg, s_t, u_t, a_t, prob_t), writing the
#: actions a_t (2,) in {-1, +1} drawn with the uniforms u_t (2,) and pi(a_i = +1 | s_t).
ACT_SIGNATURE = types.void(_ROW, _ROW, _ROW, _ROW, _ROW, _ROW)

_TH = NUM_JOINTS * STATE_DIM


class RowKernel:
    """A learner's row function as a `numba.cfunc` of a fixed signature, compiled (or
    loaded from numba's on-disk cache) the first time a run asks for `cfunc`."""

    def __init__(self, signature, py_func: Callable):
        self.signature = signature
        self.py_func = py_func
        self.compiled_here = False
        """Whether this process compiled it (a cache miss), for the warm-up's count."""
        self._cfunc: CFunc | None = None
        self._lock = threading.Lock()
        functools.update_wrapper(self, py_func)

    @property
    def cfunc(self) -> CFunc:
        """The compiled kernel (first-class function argument of the batch loops)."""
        if self._cfunc is None:
            with self._lock:
                if self._cfunc is None:
                    compiled = cfunc(self.signature, cache=True, error_model="numpy")(self.py_func)
                    self.compiled_here = compiled.cache_hits == 0
                    self._cfunc = compiled
        return self._cfunc

    def __call__(self, *args):
        return self.py_func(*args)

    def __repr__(self) -> str:
        return f"<row kernel {self.__qualname__}>"


def row_kernel(signature) -> Callable[[Callable], RowKernel]:
    """Declares a row kernel of `signature` (`STEP_SIGNATURE`, `HEALTHY_SIGNATURE` or
    `ACT_SIGNATURE`): `@row_kernel(STEP_SIGNATURE)` above the function."""
    return lambda py_func: RowKernel(signature, py_func)


def _compiled(kernel) -> CFunc:
    """The compiled cfunc of a learner's kernel: a `RowKernel`, or a `numba.cfunc` as it is."""
    return kernel.cfunc if isinstance(kernel, RowKernel) else kernel


#: Learner class -> its (act, step, healthy) kernels compiled, filled on first use.
_COMPILED: dict[type, tuple[CFunc, CFunc, CFunc]] = {}


@row_kernel(ACT_SIGNATURE)
def logistic_act(state, cfg, s_t, u_t, a_t, prob_t):
    """The paper's logistic policy (`logistic_policy.act_row`) on the row's first 6 entries."""
    logistic_policy.act_row(state[:_TH].reshape((NUM_JOINTS, STATE_DIM)), s_t, u_t, a_t, prob_t)


@runtime_checkable
class Learner(Protocol):
    """N independent learners stepped in lock-step by the trainer."""

    num_trials: int
    theta: np.ndarray
    """(N, 2, F) policy parameters (of a logistic policy; F = 3 for the paper's; see
    `policy_arrays`)."""
    t: int
    """Steps taken."""

    def act(self, s_t: np.ndarray, u_t: np.ndarray) -> np.ndarray:
        """Actions (N, 2) in {-1, +1} for features (N, 3), from uniforms (N, 2)."""

    def update(self, s_t, a_t, r_t, s_tp1, active=None) -> None:
        """Learns from the transition; rows with active False keep their state."""

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's state is finite and within `limit` in magnitude."""

    def get_state(self) -> dict[str, np.ndarray]: ...

    def set_state(self, state: dict[str, np.ndarray]) -> None: ...


def policy_arrays(learner: Learner) -> dict[str, np.ndarray]:
    """What the run's policy.npz holds for a learner, each (N, ...): its own
    `policy_arrays()` if it has one (a learner with another kind of policy, e.g. the
    Q table of `rlsnac.learners.qlearn`), else {"theta": theta}."""
    own = getattr(learner, "policy_arrays", None)
    return own() if own is not None else {"theta": learner.theta.copy()}


@njit(cache=True, error_model="numpy")
def _batch_step(step, state, cfg, s_t, a_t, prob_t, r_t, s_tp1, active, first):
    for k in range(state.shape[0]):
        if active[k]:
            step(state[k], cfg, s_t[k], a_t[k], prob_t[k], r_t[k], s_tp1[k], first)


@njit(cache=True, error_model="numpy")
def _batch_healthy(healthy, state, cfg, limit, ok):
    for k in range(state.shape[0]):
        ok[k] = healthy(state[k], cfg, limit)


@njit(cache=True, error_model="numpy")
def _batch_act(act, state, cfg, s_t, u_t, a_t, prob_t):
    for k in range(state.shape[0]):
        act(state[k], cfg, s_t[k], u_t[k], a_t[k], prob_t[k])


#: (batch dispatcher, argument kinds) -> the compiled overload's entry point.
_ENTRY_POINTS: dict[tuple, object] = {}


def _arg_kind(x) -> object:
    """What the compiled overload of a batch function depends on: an array's dtype,
    dimensions and flags, the kernel object itself, or a scalar's type."""
    if isinstance(x, np.ndarray):
        f = x.flags
        return (x.dtype.num, x.ndim, f.c_contiguous, f.writeable, f.aligned)
    if isinstance(x, bool | int | float | np.generic):  # by type, never by value
        return type(x)
    return x


def _call_batch(dispatcher, *args) -> None:
    """dispatcher(*args), through its compiled overload's entry point once it is known.

    The dispatcher re-types the first-class kernel argument (a numba FunctionType) on every
    call, three calls per step: most of a one-trial learner step from Python (a worker's
    MuJoCo trial pays it every step; docs/history.md). The entry point of the overload
    for the same argument kinds runs the same machine code without that typing."""
    key = (dispatcher, *map(_arg_kind, args))
    entry = _ENTRY_POINTS.get(key)
    if entry is not None:
        entry(*args)
        return
    dispatcher(*args)  # compiles or loads the overload, and does this call's work
    cres = dispatcher.overloads.get(tuple(dispatcher.typeof_pyval(a) for a in args))
    if cres is not None:
        _ENTRY_POINTS[key] = cres.entry_point


@njit(cache=True, error_model="numpy")
def row_within(x: np.ndarray, limit: float) -> bool:
    """Every entry of x is finite and <= limit in magnitude (NaN compares False)."""
    for v in x.ravel():
        if not abs(v) <= limit:
            return False
    return True


class RowLearner(logistic_policy.LogisticActor):
    """A learner whose per-trial state is one float64 row (see the module docstring).

    Subclasses set `layout` ({name: shape}, theta (2, F) first), `step_kernel`,
    `healthy_kernel`, `config_type`, and implement `kernel_config` and `initial_row`;
    `act_kernel` is the paper's logistic policy over s unless they set another.
    """

    layout: ClassVar[dict[str, tuple[int, ...]]]
    step_kernel: ClassVar[object]
    healthy_kernel: ClassVar[object]
    act_kernel: ClassVar[object] = logistic_act
    config_type: ClassVar[type]

    def __init__(self, config, num_trials: int):
        if not isinstance(config, self.config_type):
            raise ValueError(
                f"{type(self).__name__} needs a {self.config_type.__name__}, "
                f"got {type(config).__name__}"
            )
        first = next(iter(self.layout))
        shape = self.layout[first]
        if first != "theta" or len(shape) != 2 or shape[0] != NUM_JOINTS:
            raise ValueError(f"{type(self).__name__}.layout must start with theta (2, F)")
        if self.act_kernel is logistic_act and shape != (NUM_JOINTS, STATE_DIM):
            raise ValueError(f"{type(self).__name__}: the paper's policy needs theta (2, 3)")
        self.config = config
        self.num_trials = int(num_trials)
        self.cfg = np.ascontiguousarray(self.kernel_config, dtype=np.float64)
        self.width = sum(int(np.prod(shape)) for shape in self.layout.values())
        self._bind(np.tile(self.initial_row(), (self.num_trials, 1)))
        self.t = 0

    @property
    def kernel_config(self) -> tuple[float, ...]:
        """The constants the row step reads from `cfg`, in its order."""
        raise NotImplementedError

    def initial_row(self) -> np.ndarray:
        """(D,) the state of a trial before its first step."""
        raise NotImplementedError

    def _bind(self, state: np.ndarray) -> None:
        """Makes `state` (N, D) the learner's state and its fields named views into it."""
        self.state = np.ascontiguousarray(state, dtype=np.float64)
        if self.state.shape != (self.num_trials, self.width):
            raise ValueError(
                f"state has shape {self.state.shape}; expected ({self.num_trials}, {self.width})"
            )
        start = 0
        for name, shape in self.layout.items():
            size = int(np.prod(shape))
            view = self.state[:, start : start + size].reshape((self.num_trials, *shape))
            setattr(self, name, view)
            start += size

    @classmethod
    def compiled_kernels(cls) -> tuple[CFunc, CFunc, CFunc]:
        """(act, step, healthy) as compiled cfuncs, compiled or loaded when first asked for."""
        kernels = _COMPILED.get(cls)
        if kernels is None:
            kernels = tuple(map(_compiled, (cls.act_kernel, cls.step_kernel, cls.healthy_kernel)))
            _COMPILED[cls] = kernels
        return kernels

    def act(self, s_t: np.ndarray, u_t: np.ndarray) -> np.ndarray:
        """Actions (N, 2) for states (N, 3), from uniforms (N, 2), by the row kernel `act`
        (the one the compiled kinematic loop calls)."""
        a_t, p_t = self._act(s_t, u_t)
        self._acted = (s_t, self._theta_version, p_t)
        return a_t

    def _act(self, s_t: np.ndarray, u_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.num_trials
        s, u = logistic_policy.as_f64(s_t), logistic_policy.as_f64(u_t)
        if s.shape != (n, STATE_DIM):
            raise ValueError(f"state has shape {s.shape}; expected ({n}, 3)")
        if u.shape != (n, NUM_JOINTS):
            raise ValueError(f"uniforms have shape {u.shape}; expected {(n, NUM_JOINTS)}")
        a, p = np.empty((n, NUM_JOINTS)), np.empty((n, NUM_JOINTS))
        act = self.compiled_kernels()[0]
        _call_batch(_batch_act, act, self.state, self.cfg, s, u, a, p)
        return a, p

    def prob_plus(self, s_t: np.ndarray) -> np.ndarray:
        """pi(a_i = +1 | s_t) at the current parameters, (N, 2) (by the row kernel `act`)."""
        return self._act(s_t, np.zeros((self.num_trials, NUM_JOINTS)))[1]

    def update(
        self,
        s_t: np.ndarray,
        a_t: np.ndarray,
        r_t: np.ndarray,
        s_tp1: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """One step of every active trial after the transition (s_t, a_t, r_t, s_{t+1}).

        Overflow (e.g. covariance wind-up) gives inf/NaN silently; the trainer's
        `healthy` check catches it at this very step and records it.
        """
        prob_t = self.prob_t(s_t)
        s_t, a_t, r_t, s_tp1, active = self._check_transition(s_t, a_t, r_t, s_tp1, active)
        _call_batch(
            _batch_step, self.compiled_kernels()[1], self.state, self.cfg, s_t, a_t, prob_t,
            r_t, s_tp1, active, self.t == 0,
        )  # fmt: skip
        self.stepped(self.t + 1)

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's learner state is finite and <= limit where checked."""
        ok = np.empty(self.num_trials, dtype=bool)
        healthy = self.compiled_kernels()[2]
        _call_batch(_batch_healthy, healthy, self.state, self.cfg, float(limit), ok)
        return ok

    def get_state(self) -> dict[str, np.ndarray]:
        out = {name: getattr(self, name).copy() for name in self.layout}
        out["t"] = np.array(self.t)
        return out

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        row = np.empty((self.num_trials, self.width))
        start = 0
        for name, shape in self.layout.items():
            size = int(np.prod(shape))
            value = np.asarray(state[name], dtype=np.float64)
            if value.shape != (self.num_trials, *shape):
                raise ValueError(
                    f"state[{name!r}] has shape {value.shape}; expected {(self.num_trials, *shape)}"
                )
            row[:, start : start + size] = value.reshape(self.num_trials, size)
            start += size
        self._bind(row)
        self.stepped(int(state["t"]))
