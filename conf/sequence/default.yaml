# The embedded default: a short synthetic exercise generated on first use into the cache
# ($EETORCH_CACHE or ~/.cache/eetorch). Set path to track any directory in the shared format.
path: null
name: ${basename:${sequence.path}}
max_frames: null         # track only the first N frames
background: auto         # auto (the plate if the sequence has one, else median) | plate | median | none
background_samples: 25   # frames of the temporal median
max_size: 640            # track at most this many pixels on the longer side: larger videos (phones
                         # record 1080p and 4K) are resized for tracking, the camera scaled to match;
                         # results are in the world frame as always (eetorch.data.resize); null = as is
