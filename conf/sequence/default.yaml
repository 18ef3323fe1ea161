# The embedded default: a short synthetic exercise generated on first use into the cache
# ($EETORCH_CACHE or ~/.cache/eetorch). Set path to track any directory in the shared format.
path: null
name: ${basename:${sequence.path}}
max_frames: null         # track only the first N frames
