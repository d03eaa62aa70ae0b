"""The crawler live in a browser, on MuJoCo's own web viewer (`mujoco.studio`).

    view = LiveView.start(port=0)           # 127.0.0.1, the first free port >= 8080
    print(view.url)
    view.show(qpos, "trial 0  step 1,024 ...")   # as often as wanted; cheap
    view.close()

The view draws `models/crawler.xml` on a model and data of its own: the training's
simulators are never touched. A MuJoCo trial's pose is its physics' qpos (the same MJCF,
so the same layout); the kinematic model's pose is set on the same model, its body
position and joint angles (`pose_of`). Text beside the robot (the trial, the step, the
velocity) is an ImGui window of the viewer's plugin API, drawn into the page.

Safety: the viewer has no authentication. It listens on 127.0.0.1 unless `host` asks for
every interface (`ALL_INTERFACES`), which the caller must warn about; the package's
viewer can bind one of these two only. A port that is taken is a `ViewUnavailable` in
one line. Without the viewer's parts (`mujoco.studio` and its web assets), `check_available`
says so in one line.

Layer: simulators.
"""

from __future__ import annotations

import contextlib
import io
import socket
import threading
import time

import numpy as np

from rlsnac.core import robot

#: The MJCF's names the view needs (as `rlsnac.sims.mujoco_model`'s, which imports MuJoCo and
#: dm_control: imported only when a view is made, so that importing this module is cheap).
ROOT_X, TORSO, HOME = "root_x", "torso", "home"

#: The loopback address the view listens on by default.
LOOPBACK = "127.0.0.1"
#: `host` values that mean every interface (the viewer's only other choice).
ALL_INTERFACES = ("0.0.0.0", "::", "all")
#: Seconds the viewer has to bind its port and start.
START_TIMEOUT = 60.0


class ViewUnavailable(RuntimeError):
    """The live view cannot run here (no viewer parts, or its port is taken)."""


def check_available() -> None:
    """ViewUnavailable (one line, saying what to install) unless MuJoCo's web viewer loads."""
    try:
        from mujoco.studio import launch_web, messages, plugin, viewer_protocol  # noqa: F401
        from mujoco.studio.dear_imgui import dear_imgui  # noqa: F401
    except Exception as err:  # noqa: BLE001 - ImportError, or a version mismatch's own error
        raise ViewUnavailable(
            f"the live view needs MuJoCo's web viewer (mujoco.studio), which does not load "
            f"here ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}); "
            "install mujoco-studio with the same version as mujoco"
        ) from None


def check_host(host: str) -> str:
    """`host` as the viewer can bind it: LOOPBACK (also "localhost") or one of
    ALL_INTERFACES; ValueError otherwise."""
    if host in (LOOPBACK, "localhost"):
        return LOOPBACK
    if host in ALL_INTERFACES:
        return "::"
    raise ValueError(
        f"host {host!r} cannot be bound by MuJoCo's web viewer: give {LOOPBACK} (this machine "
        f"only, the default) or one of {', '.join(ALL_INTERFACES)} (every interface)"
    )


def port_free(host: str, port: int) -> bool:
    """Whether `port` can be bound on `host` now (as the viewer binds it)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _qpos_addresses(model) -> dict[str, int]:
    import mujoco

    names = (ROOT_X, "root_z", "root_pitch", *robot.JOINT_NAMES)
    return {n: int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
            for n in names}  # fmt: skip


def kinematic_qpos(home_qpos: np.ndarray, adr: dict, angles_deg, body_x_cm: float) -> np.ndarray:
    """The MJCF's qpos of a kinematic pose: the body flat on the floor at x (m), the arm's
    joint angles (rad); the kinematic model never lifts or tilts the body."""
    q = np.array(home_qpos, dtype=np.float64)
    q[adr[ROOT_X]] = float(body_x_cm) / 100.0
    q[adr["root_z"]] = 0.0
    q[adr["root_pitch"]] = 0.0
    for name, a in zip(robot.JOINT_NAMES, np.asarray(angles_deg, dtype=np.float64), strict=True):
        q[adr[name]] = np.deg2rad(a)
    return q


class _Pose:
    """The home qpos and joint addresses of the MJCF (compiled once per process)."""

    _cached = None

    @classmethod
    def get(cls):
        if cls._cached is None:
            import mujoco

            from rlsnac.sims.mujoco_model import MODEL_PATH

            model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
            key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME)
            cls._cached = (np.array(model.key_qpos[key]), _qpos_addresses(model))
        return cls._cached


def pose_of(sim, k: int = 0) -> np.ndarray:
    """The MJCF qpos showing trial (or env) k of `sim`: a batch simulator
    (`rlsnac.sims.batch`), a `KinematicCrawler`, or a single dm_env (kinematic or MuJoCo)."""
    from rlsnac.sims.batch import KinematicBatch, MujocoBatch
    from rlsnac.sims.kinematic import KinematicCrawler, KinematicEnv

    if isinstance(sim, KinematicBatch):
        sim = sim.crawler
    if isinstance(sim, KinematicEnv):
        sim, k = sim.sim, 0
    if isinstance(sim, KinematicCrawler):
        home, adr = _Pose.get()
        return kinematic_qpos(home, adr, sim.angles_deg[k], sim.body_x_cm[k])
    if isinstance(sim, MujocoBatch):
        sim = sim.envs[k]
    return np.array(sim.physics.data.qpos, dtype=np.float64)  # the same MJCF: the same layout


class LiveView:
    """MuJoCo's web viewer showing the crawler; `show` updates the pose and the text."""

    def __init__(self, handle, model, data, panel, host: str, port: int):
        self._handle, self.model, self.data, self._panel = handle, model, data, panel
        self.host, self.port = host, port
        self._lock = threading.Lock()
        self._closed = False

    @property
    def url(self) -> str:
        host = "localhost" if self.host in ("127.0.0.1", "::1") else socket.getfqdn()
        return f"http://{host}:{self.port}/"

    @classmethod
    def start(cls, host: str = LOOPBACK, port: int = 0, title: str = "rlsnac") -> LiveView:
        """Starts the viewer (a daemon thread of this process) on `host`:`port` (0: the
        first free port from 8080 on) and shows the crawler at home."""
        check_available()
        host = check_host(host)
        if port and not port_free(host, port):
            raise ViewUnavailable(f"port {port} is in use on {host}; choose another, or omit "
                                  "the port to take the first free one from 8080")  # fmt: skip
        import mujoco
        from mujoco.studio import launch_web, viewer_protocol, web_viewer

        from rlsnac.sims.mujoco_model import MODEL_PATH

        # The viewer prints a banner of its own; the caller prints one line with the URL.
        if hasattr(web_viewer, "_print_url_banner"):
            web_viewer._print_url_banner = lambda host, port: None
        from rlsnac.sims._live_panel import Panel

        panel = Panel()
        config = viewer_protocol.ViewerConfig(
            title=title, gfx="web", http_port=int(port), private=host == LOOPBACK
        )
        handle = launch_web.launch(config, plugins=[panel])
        deadline = time.monotonic() + START_TIMEOUT
        while not panel.ready.wait(0.05):
            if not handle.is_running() or time.monotonic() > deadline:
                try:
                    handle.close()
                except Exception as err:  # noqa: BLE001 - the viewer's own start-up error
                    raise ViewUnavailable(str(err).splitlines()[0]) from None
                raise ViewUnavailable("MuJoCo's web viewer did not start")
        model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME)
        mujoco.mj_resetDataKeyframe(model, data, key)
        # The viewer prints a line when it gets a model, from its thread: not ours to print.
        with contextlib.redirect_stdout(io.StringIO()):
            handle.set_model(model, data=data)
            panel.model_shown.wait(10.0)
        panel.torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TORSO)
        return cls(handle, model, data, panel, panel.host, panel.port)

    def show(self, qpos: np.ndarray | None, text: str) -> None:
        """Draws pose `qpos` (the MJCF's, None: unchanged) with `text` beside it."""
        import mujoco

        with self._lock:
            if self._closed:
                return
            self._panel.text = text
            if qpos is not None:
                self.data.qpos[:] = qpos
                self.data.qvel[:] = 0.0
                mujoco.mj_forward(self.model, self.data)
            self._handle.sync(self.model, self.data)

    def close(self) -> None:
        """Stops the server (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self._handle.close()
        except Exception:  # noqa: BLE001 - the viewer thread's error; the run is what matters
            pass
