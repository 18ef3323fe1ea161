# No 2-D keypoint term: the paper's training-free likelihood (the default).
source: none
