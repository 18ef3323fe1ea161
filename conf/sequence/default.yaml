# The embedded default: a short synthetic exercise generated on first use into the cache
# ($EETORCH_CACHE or ~/.cache/eetorch). Set path to track any directory in the shared format.
path: null
name: ${basename:${sequence.path}}
max_frames: null         # track only the first N frames
background: auto         # auto (the plate if the sequence has one, else median) | plate | median | none
background_samples: 25   # frames of the temporal median
