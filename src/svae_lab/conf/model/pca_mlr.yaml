# The PCA+MLR baseline (paper appendix C; docs/concepts.md#the-baselines-4-appendix-c): fitted once, in a single epoch, without an
# optimiser. The training code passes `task=`.
_target_: svae_lab.models.pca_mlr.lightning_model.PCAMLR
n_components: 30
max_iter: 2000
# Temperature scaling of the outputs, fitted on the validation runs after the test and reported
# beside the uncalibrated scores (svae_lab/evaluation/calibration.py): none | temperature.
calibrate: none
