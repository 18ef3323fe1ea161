# No session smoother: the result is the online engine's causal estimate.
name: none
