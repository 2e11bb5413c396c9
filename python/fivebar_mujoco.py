"""Benchmark B (five-bar with elastic tool, shared/model/src/model/fivebar.rs) as a MuJoCo model.

The MJCF is generated from the scenario's parameters; MuJoCo's own formulation does the rest:

- bodies in a tree (crank 1 → distal link 1; crank 2 → distal link 2 → tool), each a uniform
  slender rod (centre of mass at mid-length, central inertia m l²/12 about z), hinges about z;
- the loop P1 = P2 closed by a `connect` equality between a site at the tip of each distal link
  (a soft constraint: solref/solimp, docs/plants.md);
- the tool on a hinge at P2 whose stiffness k, spring reference δ0 and damping d are the
  torsional spring-damper acting between the tool and distal link 2;
- the tip T as a site; no gravity (g = 0 in B), no contacts; crank torques as two motors.

MuJoCo's joint coordinates are relative (each hinge angle is measured from its parent body);
ours (fivebar.rs) are absolute angles from +x, q = (θ1, θ2, φ1, φ2, ψ). With p the qpos,
q = T p:  θ1 = p0, φ1 = p0 + p1, θ2 = p2, φ2 = p2 + p3, ψ = p2 + p3 + p4, and generalized
forces map back as Tᵀ.
"""

import math

import numpy as np

N, M = 5, 2
# q = T p (rows: θ1, θ2, φ1, φ2, ψ; columns: qpos of crank 1, distal 1, crank 2, distal 2, tool).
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


def params_of(scenario: dict, nominal: bool) -> dict:
    """The five-bar parameters: the scenario's [params], with [plant.params] on top unless nominal."""
    p = dict(scenario["params"])
    if not nominal:
        p.update(scenario.get("plant", {}).get("params", {}))
    return p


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
    nominal = params_of(scenario, nominal=True)
    angles = linkage_ik(nominal, scenario["rest"]["end_point"])
    return scenario["rest"]["tool_angle"] - angles[3]


def rest_state(scenario: dict, p: dict):
    """q at rest with the end point at the nominal P0 and the nominal tool angle, in geometry p."""
    angles = linkage_ik(p, scenario["rest"]["end_point"])
    return np.array([*angles, scenario["rest"]["tool_angle"]]), np.zeros(N)


def mjcf(p: dict, delta0: float, timestep: float, integrator: str, solref, solimp) -> str:
    """The MJCF text of the five-bar with parameters p (see the module docs)."""

    def rod(mass, length):
        izz = mass * length * length / 12.0
        # Only rotation about z exists; the x and y moments only have to be valid (triangle).
        return (f'<inertial pos="{length / 2!r} 0 0" mass="{mass!r}" '
                f'diaginertia="{izz * 1e-3!r} {izz!r} {izz!r}"/>')

    p = {key: float(value) for key, value in p.items()}
    delta0 = float(delta0)
    a, l1, l2, tool = p["a"], p["l1"], p["l2"], p["L"]
    sr = " ".join(repr(float(x)) for x in solref)
    si = " ".join(repr(float(x)) for x in solimp)
    return f"""<mujoco model="funnelrt-fivebar">
  <compiler angle="radian"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 {-p.get('g', 0.0)!r}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="crank1" pos="{-a!r} 0 0">
      <joint name="theta1" type="hinge" axis="0 0 1"/>
      {rod(p["mc"], l1)}
      <body name="distal1" pos="{l1!r} 0 0">
        <joint name="phi1_rel" type="hinge" axis="0 0 1"/>
        {rod(p["md"], l2)}
        <site name="p1" pos="{l2!r} 0 0"/>
      </body>
    </body>
    <body name="crank2" pos="{a!r} 0 0">
      <joint name="theta2" type="hinge" axis="0 0 1"/>
      {rod(p["mc"], l1)}
      <body name="distal2" pos="{l1!r} 0 0">
        <joint name="phi2_rel" type="hinge" axis="0 0 1"/>
        {rod(p["md"], l2)}
        <site name="p2" pos="{l2!r} 0 0"/>
        <body name="tool" pos="{l2!r} 0 0">
          <joint name="tool" type="hinge" axis="0 0 1" stiffness="{p["k"]!r}"
                 springref="{delta0!r}" damping="{p["d"]!r}"/>
          {rod(p["mt"], tool)}
          <site name="tip" pos="{tool!r} 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="loop" site1="p1" site2="p2" solref="{sr}" solimp="{si}"/>
  </equality>
  <actuator>
    <motor name="u1" joint="theta1" gear="1"/>
    <motor name="u2" joint="theta2" gear="1"/>
  </actuator>
</mujoco>
"""


class FiveBarMujoco:
    """A MuJoCo five-bar: model, data and the conversions to and from our coordinates."""

    def __init__(self, p: dict, delta0: float, timestep: float, integrator: str, solref, solimp):
        import mujoco

        self.mj = mujoco
        self.xml = mjcf(p, delta0, timestep, integrator, solref, solimp)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.tip_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tip")
        self.p1_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "p1")
        self.p2_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "p2")
        self.timestep = timestep

    def set_state(self, q, v, t: float) -> None:
        """Sets (q, v) in our absolute coordinates at time t (s)."""
        self.data.qpos[:] = T_INV @ np.asarray(q, dtype=float)
        self.data.qvel[:] = T_INV @ np.asarray(v, dtype=float)
        self.data.time = t
        self.mj.mj_forward(self.model, self.data)

    def q(self) -> np.ndarray:
        """Absolute angles (θ1, θ2, φ1, φ2, ψ) (rad)."""
        return T @ self.data.qpos

    def v(self) -> np.ndarray:
        """Absolute angular velocities (rad/s)."""
        return T @ self.data.qvel

    def tip(self) -> np.ndarray:
        """Tool tip T = (x, y) (m) at the current state."""
        return self.data.site_xpos[self.tip_id][:2].copy()

    def loop_gap(self) -> float:
        """‖P1 − P2‖ (m): how far MuJoCo's soft loop closure is open."""
        return float(np.linalg.norm(self.data.site_xpos[self.p1_id] - self.data.site_xpos[self.p2_id]))

    def loop_gap_rate(self) -> float:
        """‖d/dt (P1 − P2)‖ (m/s), from the site Jacobians."""
        jp = np.zeros((3, self.model.nv))
        jq = np.zeros((3, self.model.nv))
        self.mj.mj_jacSite(self.model, self.data, jp, None, self.p1_id)
        self.mj.mj_jacSite(self.model, self.data, jq, None, self.p2_id)
        return float(np.linalg.norm((jp - jq) @ self.data.qvel))

    def step(self, u, generalized_force, hold: float) -> None:
        """Advances by `hold` seconds with crank torques u and a generalized force (our
        coordinates) held, in round(hold / timestep) MuJoCo steps (one `mj_step` call)."""
        self.data.ctrl[:] = u
        self.data.qfrc_applied[:] = T.T @ np.asarray(generalized_force, dtype=float)
        self.mj.mj_step(self.model, self.data, nstep=max(1, round(hold / self.timestep)))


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
