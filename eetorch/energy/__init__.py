"""The energy: cost terms that score a batch of poses against the evidence of a frame.

The inference engines (:mod:`eetorch.inference`) minimise or sample the same terms: the 2-D
keypoint reprojection and robust losses (:mod:`eetorch.energy.robust`), the keypoint evidence
of a sequence (:mod:`eetorch.energy.keypoints`), the given root (:mod:`eetorch.energy.root`);
the paper's image likelihood is :mod:`eetorch.likelihood` with its building blocks
(:mod:`eetorch.apertures`, :mod:`eetorch.histograms`, :mod:`eetorch.emd`,
:mod:`eetorch.features`)."""
