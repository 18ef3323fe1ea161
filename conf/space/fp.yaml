# Full-pose space, eq. (9): every joint angle is filtered (the paper's baseline).
name: fp
sigma_rot: 0.03          # per-frame noise std of every rotation (rad)
sigma_trans: 0.005       # per-frame noise std of the root translation (m)
damping: 0.5             # velocity weight of the second-order model (1 = the paper's eq. (9))
limits: reflect          # reflect | clamp at the joint limits
estimate_mode: pose
