# CMU 138_01 (../shared/data/exercises/138_01.bvh): "Marching", high knees, travelling forward.
# 807 frames at 120 fps (6.72 s); frame 0 is the conversion's synthetic T-pose, so the segment
# starts at 0.1 s. The subject stands still until about 1 s, then marches to the end.
segments:
  - {start: 0.1, end: 6.72, exercise: marching}
