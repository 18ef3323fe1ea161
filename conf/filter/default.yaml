# Bootstrap particle filter.
resampler: multinomial   # multinomial (the paper) | systematic | stratified | residual
ess_threshold: 1.0       # 1 = resample every frame (the paper); else when ESS < threshold * P
estimator: mean          # mean (the paper) | max
