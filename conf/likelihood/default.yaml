# Image likelihood of Sec. 4 (eetorch.likelihood.LikelihoodConfig).
bins: 16
patch: 14                # aperture samples per axis
kernel: triangular
bandwidth: 1.0
orientation_period: 6.283185307179586
min_length: 1.0
bg_threshold: 0.1
bg_scale: 0.25
bg_mahalanobis: 2.5
bg_softness: 0.25
alpha_B: 10.0
temperature: 0.05
chunk: 1024
gradient: direct         # direct separable Sobel (fast path) | kornia (straightforward)
