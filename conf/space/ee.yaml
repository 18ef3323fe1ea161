# End-effector space, eq. (10)-(11): head + both hands relative to the head, poses by IK.
name: ee
sigma: [0.01, 0.04]      # per-frame noise std (m): head, hands
damping: 1.0             # velocity weight of the second-order model (1 = the paper)
project_state: true      # state := end-effector positions the IK pose reaches
estimate_mode: state     # state: IK of the weighted mean state; pose: mean joint angles
stiffness:               # IK damping weight per DOF-name prefix (larger moves less)
  root: 10.0
  spine: 3.0
