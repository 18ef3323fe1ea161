# End-effector space, eq. (10)-(11): head + both hands relative to the head, poses by IK.
name: ee
sigma: [0.015, 0.03]     # per-frame noise std (m): head, hands[, thorax] (thorax: default the head's);
                         # the head's 15 mm follows a bending trunk (the paper's experiments: 5 mm)
damping: 0.5             # velocity weight of the second-order model (1 = the paper's eq. (11);
                         # it diverges on the synthetic benchmark, see docs/notebook/paper-synthetic.md)
project_state: true      # state := end-effector positions the IK pose reaches
estimate_mode: pose      # pose: weighted mean joint angles (as accurate as state on the mocap dev
                         # and test sets, without its IK solve per frame); state: IK of the mean state
stiffness:               # IK damping weight per DOF-name prefix (larger moves less)
  root: 10000.0
  spine: 10.0
root: state              # ik: the root is solved by the IK (held by its stiffness, the paper);
                         # state: root_dofs are filtered with their own dynamics, head relative to the pelvis
root_dofs: [root_yaw]    # the pelvis's yaw (the subject turns); its position is keypoints.root's
root_sigma: [0.0, 0.05]  # per-frame noise std of the filtered root: translation (m), rotation (rad)
                         # (the paper's experiments: root ik; without keypoints root ik is better)
root_damping: 0.5        # velocity weight of the root's second-order model
thorax: false            # the thorax as a fourth end-effector (relative to the head): the filter
                         # then chooses the trunk's lean instead of the IK's stiffness
