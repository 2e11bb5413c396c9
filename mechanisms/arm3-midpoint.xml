<!-- Benchmark C-midpoint (issue 26): mechanisms/arm3.xml with the output site moved along link 3
     to 0.6 l3 = 0.09 m from joint 3 (instead of its end point), which makes the zero dynamics
     stable (docs/mechanisms.md). Otherwise the same arm:
     a planar three-link serial arm in the horizontal plane. Base joint
     at the origin, relative hinge joints, links uniform rods of lengths (0.30, 0.30, 0.15) m and
     masses (1.0, 0.8, 0.2) kg; joints 1 and 2 driven by motors (N m), joint 3 passive with a
     torsion spring k3 = 0.05 N m/rad (rest angle 0) and damper d3 = 0.002 N m s/rad; the output
     is the end point of link 3. The file is drawn with every joint at 0 (the arm along +x); the
     scenarios' rest configuration is q0 = (0.3, 1.2, 0) rad. -->
<mujoco model="arm3-midpoint">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <inertial pos="0.15 0 0" mass="1.0" diaginertia="1e-09 0.0075 0.0075"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <inertial pos="0.15 0 0" mass="0.8" diaginertia="1e-09 0.005999999999999999 0.005999999999999999"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" stiffness="0.05" springref="0" damping="0.002"/>
          <inertial pos="0.075 0 0" mass="0.2" diaginertia="1e-09 0.00037499999999999995 0.00037499999999999995"/>
          <site name="tip" pos="0.09 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="u1" joint="j1" gear="1"/>
    <motor name="u2" joint="j2" gear="1"/>
  </actuator>
</mujoco>
