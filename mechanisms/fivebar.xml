<!-- Benchmark B of docs/benchmark-systems.md as MJCF: a planar five-bar linkage carrying an
     elastic tool, in the horizontal plane (gravity along -z does no work on the z hinges).
     The bodies are placed at the nominal rest configuration of scenarios/b-nominal.toml (end
     point P0 = (0, 0.33) m, tool vertical at its spring rest angle), so that qpos0 is that rest
     configuration and every joint angle is measured from it. Each body's x axis runs along its
     rod; cranks and distal links are uniform rods, the loop closes where the two distal links
     meet (equality connect of the two distal links' end sites, end1 and end2, so that a plant
     with other link lengths moves each end by name), the tool's spring (k, d) acts between the tool and distal link 2.
     docs/mechanisms.md says which MJCF subset funnelrt reads. -->
<mujoco model="fivebar">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="crank1" pos="-0.1 0 0" euler="0 0 2.073474820123413">
      <joint name="theta1" type="hinge" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="0.8" diaginertia="1e-09 0.0026666666666666674 0.0026666666666666674"/>
      <body name="distal1" pos="0.2 0 0" euler="0 0 -1.4060521265963293">
        <joint name="phi1" type="hinge" axis="0 0 1"/>
        <inertial pos="0.125 0 0" mass="0.6" diaginertia="1e-09 0.0031249999999999997 0.0031249999999999997"/>
        <site name="end1" pos="0.25 0 0"/>
      </body>
    </body>
    <body name="crank2" pos="0.1 0 0" euler="0 0 1.0681178334663803">
      <joint name="theta2" type="hinge" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="0.8" diaginertia="1e-09 0.0026666666666666674 0.0026666666666666674"/>
      <body name="distal2" pos="0.2 0 0" euler="0 0 1.4060521265963288">
        <joint name="phi2" type="hinge" axis="0 0 1"/>
        <inertial pos="0.125 0 0" mass="0.6" diaginertia="1e-09 0.0031249999999999997 0.0031249999999999997"/>
        <site name="end2" pos="0.25 0 0"/>
        <body name="tool" pos="0.25 0 0" euler="0 0 -0.9033736332678126">
          <joint name="wrist" type="hinge" axis="0 0 1" stiffness="0.1" springref="0" damping="0.005"/>
          <inertial pos="0.075 0 0" mass="0.4" diaginertia="1e-09 0.0007499999999999999 0.0007499999999999999"/>
          <site name="tip" pos="0.15 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="loop" site1="end1" site2="end2"/>
  </equality>
  <actuator>
    <motor name="u1" joint="theta1" gear="1"/>
    <motor name="u2" joint="theta2" gear="1"/>
  </actuator>
</mujoco>
