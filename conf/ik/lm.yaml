# Projected Levenberg-Marquardt (the default, second-order).
method: lm
max_iter: 5
tol: 0.001
damping: 0.001
