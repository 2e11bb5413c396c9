#!/usr/bin/env python3
"""A scenario's own mechanism file (`model = "PATH.xml"`, docs/mechanisms.md) loaded by MuJoCo:
the file the controller's model was built from, with the scenario's [plant.params] applied by
element name and attribute, the MJCF settings of docs/plants.md written into it (timestep,
integrator, and every `connect`'s solref/solimp), and the same interface as
python/fivebar_mujoco.py's FiveBarMujoco.

Coordinates: a file's coordinates are MuJoCo's own (one per joint, measured from the drawn
pose, qpos0 = 0 for the subset's hinges and slides), so q = qpos and v = qvel, the inputs are
`ctrl` and a generalized force is `qfrc_applied` directly.
"""

import os
import xml.etree.ElementTree as ET

import numpy as np


def is_file_model(scenario: dict) -> bool:
    """True when the scenario names a mechanism file."""
    return str(scenario.get("model", "")).endswith(".xml")


def file_path(scenario_path: str, scenario: dict) -> str:
    """The mechanism file's path (relative to the scenario file)."""
    return os.path.join(os.path.dirname(os.path.abspath(scenario_path)), scenario["model"])


def _point(value) -> str:
    values = [float(x) for x in value]
    if len(values) == 2:
        values.append(0.0)
    return " ".join(repr(x) for x in values)


def apply_params(root, params: dict) -> None:
    """Applies `"ELEMENT.ATTRIBUTE" = value` changes (the keys funnelrt's scenario reader
    accepts, docs/mechanisms.md) to the parsed file."""
    named = {e.get("name"): e for e in root.iter() if e.get("name") is not None}
    for key, value in params.items():
        name, _, attribute = key.partition(".")
        element = named.get(name)
        if element is None:
            raise ValueError(f"{key}: no element named `{name}`")
        tag = element.tag
        if tag == "body" and attribute == "pos":
            element.set("pos", _point(value))
        elif tag == "body" and attribute == "inertial.pos":
            element.find("inertial").set("pos", _point(value))
        elif tag == "body" and attribute == "mass":
            element.find("inertial").set("mass", repr(float(value)))
        elif tag == "body" and attribute == "diaginertia":
            inertial = element.find("inertial")
            d = [float(x) for x in inertial.get("diaginertia").split()]
            d[2] = float(value)
            # The in-plane inertias do no work on z hinges; MuJoCo asks A + B >= C of them.
            d[1] = max(d[1], d[2] - d[0])
            inertial.set("diaginertia", " ".join(repr(x) for x in d))
        elif tag == "site" and attribute == "pos":
            element.set("pos", _point(value))
        elif tag == "joint" and attribute in ("stiffness", "damping", "springref"):
            element.set(attribute, repr(float(value)))
        elif tag == "motor" and attribute == "gear":
            element.set("gear", repr(float(value)))
        else:
            raise ValueError(f"{key}: attribute `{attribute}` of <{tag}> is not changeable")


def mjcf(path: str, params: dict, timestep: float, integrator: str, solref, solimp) -> str:
    """The file's text with `params` and the settings applied."""
    root = ET.parse(path).getroot()
    apply_params(root, params)
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(0, option)
    option.set("timestep", repr(float(timestep)))
    option.set("integrator", integrator)
    for connect in root.iter("connect"):
        connect.set("solref", " ".join(repr(float(x)) for x in solref))
        connect.set("solimp", " ".join(repr(float(x)) for x in solimp))
    return ET.tostring(root, encoding="unicode")


class FileMujoco:
    """A MuJoCo model of a mechanism file: model, data, the output site and the loop gaps."""

    def __init__(self, path: str, params: dict, timestep: float, integrator: str, solref, solimp):
        import mujoco

        self.mj = mujoco
        self.xml = mjcf(path, params, timestep, integrator, solref, solimp)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.n, self.m = self.model.nq, self.model.nu
        self.tip_id = 0  # the subset has exactly one site, the output
        self.timestep = timestep
        # Each connect's two points: body 1's anchor, and the point of body 2 that coincides with
        # it in the drawn pose (MuJoCo's rule), both in their body's frame.
        mujoco.mj_forward(self.model, self.data)
        self.loops = []
        for i in range(self.model.neq):
            b1, b2 = int(self.model.eq_obj1id[i]), int(self.model.eq_obj2id[i])
            a1 = self.model.eq_data[i][:3].copy()
            world = self.data.xpos[b1] + self.data.xmat[b1].reshape(3, 3) @ a1
            a2 = self.data.xmat[b2].reshape(3, 3).T @ (world - self.data.xpos[b2])
            self.loops.append((b1, a1, b2, a2))

    def _refresh(self) -> None:
        self.mj.mj_kinematics(self.model, self.data)
        self.mj.mj_comPos(self.model, self.data)

    def set_state(self, q, v, t: float) -> None:
        """Sets (q, v) in the file's coordinates at time t (s)."""
        self.data.qpos[:] = np.asarray(q, dtype=float)
        self.data.qvel[:] = np.asarray(v, dtype=float)
        self.data.time = t
        self.mj.mj_forward(self.model, self.data)

    def q(self) -> np.ndarray:
        """Joint coordinates (rad or m)."""
        return self.data.qpos.copy()

    def v(self) -> np.ndarray:
        """Joint rates."""
        return self.data.qvel.copy()

    def tip(self) -> np.ndarray:
        """The output site (x, y) (m)."""
        return self.data.site_xpos[self.tip_id][:2].copy()

    def _points(self, body, anchor):
        return self.data.xpos[body] + self.data.xmat[body].reshape(3, 3) @ anchor

    def loop_gap(self) -> float:
        """Largest ‖p1 − p2‖ over the connects (m): how far MuJoCo's soft closure is open."""
        gaps = [np.linalg.norm(self._points(b1, a1) - self._points(b2, a2)) for b1, a1, b2, a2 in self.loops]
        return float(max(gaps, default=0.0))

    def loop_gap_rate(self) -> float:
        """Largest ‖d/dt (p1 − p2)‖ (m/s), from the point Jacobians."""
        rates = [0.0]
        for b1, a1, b2, a2 in self.loops:
            j1 = np.zeros((3, self.model.nv))
            j2 = np.zeros((3, self.model.nv))
            self.mj.mj_jac(self.model, self.data, j1, None, self._points(b1, a1), b1)
            self.mj.mj_jac(self.model, self.data, j2, None, self._points(b2, a2), b2)
            rates.append(float(np.linalg.norm((j1 - j2) @ self.data.qvel)))
        return max(rates)

    def step(self, u, generalized_force, hold: float) -> None:
        """Advances by `hold` seconds with the motor inputs u and a generalized force held, in
        round(hold / timestep) MuJoCo steps (one `mj_step` call); positions refreshed after."""
        self.data.ctrl[:] = u
        self.data.qfrc_applied[:] = np.asarray(generalized_force, dtype=float)
        self.mj.mj_step(self.model, self.data, nstep=max(1, round(hold / self.timestep)))
        self._refresh()
