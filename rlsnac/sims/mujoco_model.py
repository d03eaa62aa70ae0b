"""The crawler's MJCF model: where it is, compiled once per file, and checked to be a crawler.

Used by `rlsnac.sims.mujoco_crawler`, which imports MuJoCo first (with a clear error where
its GL backend does not load).

Layer: simulators.
"""

from __future__ import annotations

import collections
from pathlib import Path

import mujoco as mj
import numpy as np
from dm_control.mujoco import wrapper

from rlsnac.core import robot

#: The MJCF model: the package's rlsnac/sims/models/crawler.xml. In the repository it is a
#: symlink to the one source, models/crawler.xml; a wheel holds a copy. Where a checkout
#: keeps symlinks as text files (git on Windows without core.symlinks), that file holds the
#: link's target, which is followed (a path relative to the link, as git wrote it).
MODEL_PATH = (Path(__file__).parent / "models" / "crawler.xml").resolve()
if MODEL_PATH.is_file() and MODEL_PATH.stat().st_size < 200:  # the link as a text file
    MODEL_PATH = (MODEL_PATH.parent / MODEL_PATH.read_text().strip()).resolve()

#: The model's elements the simulator looks up by name (besides the arm's joints and
#: actuators, named as `rlsnac.core.robot.JOINT_NAMES`).
ROOT_X, TORSO, TIP, FLOOR, HOME = "root_x", "torso", "tip", "floor", "home"

#: (path, the file's bytes) -> the model MuJoCo compiled from them (a few models at most).
_COMPILED: collections.OrderedDict[tuple[str, bytes], wrapper.MjModel] = collections.OrderedDict()


def compiled_model(path: Path) -> wrapper.MjModel:
    """A copy of the model compiled from the XML file at `path`.

    Compiling the XML is most of an env's construction (~25 ms), and pool workers, vector
    envs and tests build many envs of one file: the compiled model is kept, keyed by the
    file's bytes (an edited file compiles again), and each env gets its own copy
    (`mj_copyModel`: the same numbers, so the same simulation). A file that cannot be read
    goes to MuJoCo, which reports it in its own words."""
    try:
        key = (str(path), path.read_bytes())
    except OSError:
        return wrapper.MjModel.from_xml_path(str(path))
    model = _COMPILED.get(key)
    if model is None:
        model = _COMPILED[key] = wrapper.MjModel.from_xml_path(str(path))
        while len(_COMPILED) > 4:
            _COMPILED.popitem(last=False)
    return model.copy()


def model_problem(model: wrapper.MjModel) -> str | None:
    """What makes the model unusable as the crawler, or None."""
    joints = list(robot.JOINT_NAMES)
    required = [("joint", n) for n in (*joints, ROOT_X)] + [("actuator", n) for n in joints]
    required += [("geom", TIP), ("geom", FLOOR), ("body", TORSO), ("key", HOME)]
    for kind, name in required:
        if model.name2id(name, kind) < 0:
            return f"no {kind} named {name!r}"
    if model.nu != robot.NUM_JOINTS:
        return f"{model.nu} actuators, expected {robot.NUM_JOINTS}"
    lo = np.deg2rad(robot.JOINT_LOWER_DEG)
    hi = np.deg2rad(robot.JOINT_UPPER_DEG)
    for i, name in enumerate(joints):
        j = model.name2id(name, "joint")
        a = model.name2id(name, "actuator")
        if model.jnt_type[j] != mj.mjtJoint.mjJNT_HINGE:
            return f"joint {name!r} is not a hinge"
        if not np.allclose(model.jnt_range[j], [lo[i], hi[i]], rtol=0.0, atol=1e-9):
            return f"joint {name!r} range {np.rad2deg(model.jnt_range[j])} deg is not the spec's"
        if model.actuator_trnid[a, 0] != j:
            return f"actuator {name!r} does not drive joint {name!r}"
        if model.actuator_dyntype[a] != mj.mjtDyn.mjDYN_INTEGRATOR or model.actuator_actadr[a] < 0:
            return f"actuator {name!r} is not an intvelocity servo"
        if not model.actuator_actlimited[a] or not np.allclose(
            model.actuator_actrange[a], model.jnt_range[j], rtol=0.0, atol=1e-9
        ):
            return f"actuator {name!r} target is not limited to the joint range"
    return None
