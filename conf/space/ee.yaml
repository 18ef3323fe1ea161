# End-effector space, eq. (10)-(11): head + both hands relative to the head, poses by IK.
name: ee
sigma: [0.005, 0.03]     # per-frame noise std (m): head, hands
damping: 0.5             # velocity weight of the second-order model (1 = the paper's eq. (11);
                         # it diverges on the synthetic benchmark, see docs/results.md)
project_state: true      # state := end-effector positions the IK pose reaches
estimate_mode: state     # state: IK of the weighted mean state; pose: mean joint angles
stiffness:               # IK damping weight per DOF-name prefix (larger moves less)
  root: 10000.0
  spine: 10.0
