# Upper-body model (eetorch/body/skeleton.py documents every joint, axis and limit).
spine_segments: 5        # 5 segments -> 47 DOF as in the paper
hand_ratio: 0.7          # hand length / forearm length
head_top_ratio: 1.2      # (head centre -> crown) / (neck -> head centre)
fk_backend: fused        # fused (level-wise fused kernel) | fused_balls (ball by ball) | pk (pytorch-kinematics chain)
limb_widths:             # w_n = lambda_2 / lambda_1 of eq. (18), (width / length)^2
  torso: 0.5
  head: 0.7
  l_upper_arm: 0.11
  r_upper_arm: 0.11
  l_forearm: 0.09
  r_forearm: 0.09
  l_hand: 0.25
  r_hand: 0.25
