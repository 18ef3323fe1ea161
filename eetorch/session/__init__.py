"""The session pipeline: a source (sequence, video, camera), the detector worker, the engine,
the smoother and the sinks.

- :mod:`~eetorch.session.pipeline`: a whole run (``python -m eetorch.run``): build, track, smooth, write.
- :mod:`~eetorch.session.build`: what a session is built from (subject, space, terms, engines'
  settings, keypoint evidence, smoother), shared by a run and a live session.
- :mod:`~eetorch.session.stream`: frame by frame, for a live source.
- :mod:`~eetorch.session.detector`: the detector worker beside the engine.
- :mod:`~eetorch.session.init`: the start pose, camera and subject found in the first frames.
"""
