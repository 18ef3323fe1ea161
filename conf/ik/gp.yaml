# The paper's gradient projection with Armijo backtracking.
method: gp
max_iter: 30
tol: 0.001
armijo: 0.0001
backtracks: 12
