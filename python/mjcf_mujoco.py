#!/usr/bin/env python3
"""A mechanism file loaded by MuJoCo (docs/plants.md, docs/mechanisms.md): a scenario's own file
(`model = "PATH.xml"`) with the scenario's [plant.params] applied by element name and attribute,
or, for the built-in benchmark B (`model = "fivebar"`), mechanisms/fivebar.xml with the
scenario's five-bar parameters written into it by the same attributes; the MJCF settings of
docs/plants.md (timestep, integrator, and every `connect`'s solref/solimp) written into either.

Coordinates: a file's coordinates are MuJoCo's own (one per joint, measured from the drawn
pose, qpos0 = 0 for the subset's hinges and slides), so q = qpos and v = qvel, the inputs are
`ctrl` and a generalized force is `qfrc_applied` directly. The built-in five-bar's coordinates
are absolute angles q = (θ1, θ2, φ1, φ2, ψ) from +x (shared/model/src/model/fivebar.rs), the
file's relative ones from its drawn pose: q = T (qpos + p_drawn), p_drawn the file's euler
angles, and generalized forces map back as Tᵀ (BuiltinFiveBar).
"""

import math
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
        self.timestep = timestep
        # Each connect's two points in their body's frame: for a site connect the two sites;
        # otherwise body 1's anchor and the point of body 2 that coincides with it in the drawn
        # pose (MuJoCo's rule).
        mujoco.mj_forward(self.model, self.data)
        self.loops = []
        anchors = set()
        for i in range(self.model.neq):
            o1, o2 = int(self.model.eq_obj1id[i]), int(self.model.eq_obj2id[i])
            if int(self.model.eq_objtype[i]) == int(mujoco.mjtObj.mjOBJ_SITE):
                anchors.update((o1, o2))
                b1, b2 = int(self.model.site_bodyid[o1]), int(self.model.site_bodyid[o2])
                a1, a2 = self.model.site_pos[o1].copy(), self.model.site_pos[o2].copy()
            else:
                b1, b2 = o1, o2
                a1 = self.model.eq_data[i][:3].copy()
                world = self.data.xpos[b1] + self.data.xmat[b1].reshape(3, 3) @ a1
                a2 = self.data.xmat[b2].reshape(3, 3).T @ (world - self.data.xpos[b2])
            self.loops.append((b1, a1, b2, a2))
        # The output is the one site that no connect names (funnelrt's reader checks it).
        self.tip_id = next(s for s in range(self.model.nsite) if s not in anchors)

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


# The MJCF settings of docs/plants.md: one RK4 step per 1 ms control period; the loop
# constraint as stiff as MuJoCo allows at that step (time constant 2·timestep, the smallest
# without disabling `refsafe`; critical damping; impedance 0.9999 over the whole width).
DEFAULT_SETTINGS = {
    "timestep": 1e-3,
    "integrator": "RK4",
    "solref": (2e-3, 1.0),
    "solimp": (0.9999, 0.9999, 0.001, 0.5, 2.0),
}


def add_setting_arguments(ap) -> None:
    """--timestep, --integrator, --solref, --solimp (defaults: DEFAULT_SETTINGS)."""
    d = DEFAULT_SETTINGS
    ap.add_argument("--timestep", type=float, default=d["timestep"], help="MuJoCo timestep (s)")
    ap.add_argument("--integrator", default=d["integrator"], choices=["Euler", "RK4", "implicit", "implicitfast"])
    ap.add_argument("--solref", default=",".join(map(str, d["solref"])), help="loop constraint solref (timeconst,dampratio)")
    ap.add_argument("--solimp", default=",".join(map(str, d["solimp"])), help="loop constraint solimp (5 numbers)")


def settings_from(args) -> dict:
    """The MJCF settings chosen on the command line."""
    return {
        "timestep": args.timestep,
        "integrator": args.integrator,
        "solref": tuple(float(x) for x in args.solref.split(",")),
        "solimp": tuple(float(x) for x in args.solimp.split(",")),
    }


# Benchmark B through mechanisms/fivebar.xml.

FIVEBAR_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "mechanisms", "fivebar.xml")
# q = T p (rows: θ1, θ2, φ1, φ2, ψ; columns: the file's joints theta1, phi1, theta2, phi2, wrist).
T = np.array(
    [
        [1, 0, 0, 0, 0],
        [0, 0, 1, 0, 0],
        [1, 1, 0, 0, 0],
        [0, 0, 1, 1, 0],
        [0, 0, 1, 1, 1],
    ],
    dtype=float,
)
T_INV = np.linalg.inv(T)
# The file's bodies in the order of its joints.
FIVEBAR_BODIES = ("crank1", "distal1", "crank2", "distal2", "tool")


def fivebar_params(scenario: dict, nominal: bool) -> dict:
    """The five-bar parameters: the scenario's [params], with [plant.params] on top unless nominal."""
    p = dict(scenario["params"])
    if not nominal:
        p.update(scenario.get("plant", {}).get("params", {}))
    return {key: float(value) for key, value in p.items()}


def linkage_ik(p: dict, point) -> np.ndarray:
    """(θ1, θ2, φ1, φ2) putting the end point at `point`, elbows outward (fivebar.rs linkage_ik)."""
    l1, l2 = p["l1"], p["l2"]
    out = np.zeros(4)
    for i, base_x in enumerate((-p["a"], p["a"])):
        dx, dy = point[0] - base_x, point[1]
        dist = math.hypot(dx, dy)
        if dist > l1 + l2 or dist < abs(l1 - l2) or dist == 0.0:
            raise ValueError(f"end point {point} out of reach of leg {i + 1}")
        beta = math.acos(max(-1.0, min(1.0, (l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist))))
        direction = math.atan2(dy, dx)
        theta = direction + beta if i == 0 else direction - beta
        bx, by = base_x + l1 * math.cos(theta), l1 * math.sin(theta)
        out[i] = theta
        out[2 + i] = math.atan2(point[1] - by, point[0] - bx)
    return out


def spring_rest_angle(scenario: dict) -> float:
    """δ0 = ψ − φ2 at the scenario's rest, in the NOMINAL geometry (docs/models.md)."""
    nominal = fivebar_params(scenario, nominal=True)
    angles = linkage_ik(nominal, scenario["rest"]["end_point"])
    return scenario["rest"]["tool_angle"] - angles[3]


def fivebar_rest_state(scenario: dict, p: dict):
    """q at rest with the end point at the nominal P0 and the nominal tool angle, in geometry p."""
    angles = linkage_ik(p, scenario["rest"]["end_point"])
    return np.array([*angles, scenario["rest"]["tool_angle"]]), np.zeros(5)


def drawn_angles(path: str) -> np.ndarray:
    """The file's drawn relative angles p_drawn (each body's `euler` z, rad), in joint order."""
    bodies = {b.get("name"): b for b in ET.parse(path).getroot().iter("body")}
    return np.array([float(bodies[name].get("euler", "0 0 0").split()[2]) for name in FIVEBAR_BODIES])


def fivebar_attributes(p: dict, delta0: float, drawn: np.ndarray) -> dict:
    """The five-bar parameters p as fivebar.xml's attributes (docs/mechanisms.md): uniform rods
    (centre of mass at mid-length, inertia m l²/12), the loop's end sites and the tool's joint at
    the distal links' ends, the tip at the tool's end, and the wrist's spring reference
    δ0 − p_drawn[wrist] (the file measures the wrist from its drawn angle)."""
    a, l1, l2, tool = p["a"], p["l1"], p["l2"], p["L"]
    out = {"crank1.pos": [-a, 0.0], "crank2.pos": [a, 0.0], "distal1.pos": [l1, 0.0],
           "distal2.pos": [l1, 0.0], "end1.pos": [l2, 0.0], "end2.pos": [l2, 0.0],
           "tool.pos": [l2, 0.0], "tip.pos": [tool, 0.0], "wrist.stiffness": p["k"],
           "wrist.damping": p["d"], "wrist.springref": delta0 - drawn[4]}
    for body, mass, length in (("crank1", p["mc"], l1), ("crank2", p["mc"], l1), ("distal1", p["md"], l2),
                               ("distal2", p["md"], l2), ("tool", p["mt"], tool)):
        out[f"{body}.inertial.pos"] = [length / 2, 0.0]
        out[f"{body}.mass"] = mass
        out[f"{body}.diaginertia"] = mass * length * length / 12.0
    return out


class BuiltinFiveBar(FileMujoco):
    """Benchmark B (`model = "fivebar"`) as MuJoCo reads mechanisms/fivebar.xml, in the built-in
    model's absolute coordinates q = (θ1, θ2, φ1, φ2, ψ) = T (qpos + p_drawn)."""

    def __init__(self, p: dict, delta0: float, timestep: float, integrator: str, solref, solimp):
        self.drawn = drawn_angles(FIVEBAR_FILE)
        super().__init__(FIVEBAR_FILE, fivebar_attributes(p, delta0, self.drawn), timestep, integrator, solref,
                         solimp)

    def set_state(self, q, v, t: float) -> None:
        """Sets (q, v) in the built-in absolute coordinates at time t (s)."""
        super().set_state(T_INV @ np.asarray(q, dtype=float) - self.drawn, T_INV @ np.asarray(v, dtype=float), t)

    def q(self) -> np.ndarray:
        """Absolute angles (θ1, θ2, φ1, φ2, ψ) (rad)."""
        return T @ (self.data.qpos + self.drawn)

    def v(self) -> np.ndarray:
        """Absolute angular velocities (rad/s)."""
        return T @ self.data.qvel

    def step(self, u, generalized_force, hold: float) -> None:
        """FileMujoco.step with a generalized force in the built-in coordinates (Tᵀ f)."""
        super().step(u, T.T @ np.asarray(generalized_force, dtype=float), hold)
