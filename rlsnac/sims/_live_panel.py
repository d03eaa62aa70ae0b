"""The live view's viewer-side plugin (`rlsnac.sims.live_view`): an ImGui window with the
caller's text in the page's corner, a camera that follows the body, and the viewer's host
and port once it has bound them.

Imported only once `live_view.check_available` passed. No `from __future__ import
annotations` here: the viewer's `messages.handler` reads each handler's event type from
its annotation, which must then be the class itself.

Layer: simulators.
"""

import threading

import mujoco
from mujoco.studio import messages, plugin
from mujoco.studio.dear_imgui import dear_imgui as imgui


class Panel(plugin.ViewerPlugin):
    """Shows `text` (set from any thread) and aims the camera at body `torso` once."""

    def __init__(self):
        self.text = ""
        self.torso = -1
        self.ready = threading.Event()
        self.model_shown = threading.Event()
        self.host, self.port = "", 0
        self._aimed = False

    @messages.handler
    def on_init(self, event: plugin.ViewerInitEvent) -> None:
        self.host, self.port = str(event.viewer.host), int(event.viewer.port)
        self.ready.set()

    @messages.handler(priority=messages.Priority.LOWEST)
    def on_model(self, _: messages.PostModelEvent) -> None:
        self.model_shown.set()

    @messages.handler
    def on_gui(self, _: messages.BuildGuiEvent) -> None:
        if not self._aimed and self.torso >= 0:  # once: the user may move it after
            cam = self.viewer.camera
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self.torso
            cam.distance, cam.azimuth, cam.elevation = 1.6, 90.0, -12.0
            self._aimed = True
        imgui.SetNextWindowPos(imgui.Vec2(10, 10), imgui.Cond.Always)
        imgui.Begin("rlsnac crawler", None, imgui.WindowFlags.AlwaysAutoResize)
        imgui.TextUnformatted(self.text)
        imgui.End()
