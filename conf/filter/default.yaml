# Bootstrap particle filter.
resampler: multinomial   # multinomial (the paper) | systematic | stratified | residual
ess_threshold: 1.0       # 1 = resample every frame (the paper); else when ESS < threshold * P
estimator: mean          # mean (the paper) | max
partitioned: false       # partitioned sampling: torso, then left arm, then right arm, each weighted
                         # by its own limbs (+ 1/3 of the background term) and resampled
layers: 1                # annealing layers per propagation (annealed particle filter; 0 = none, the paper)
beta: 0.5                # likelihood exponent of the annealing layers
shrink: 0.5              # diffusion noise of annealing layer m: shrink^m x the dynamics' noise
