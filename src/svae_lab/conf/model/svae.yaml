# The supervised VAE (paper §3; docs/concepts.md#the-svae-3). The training code passes `task=`.
_target_: svae_lab.models.svae.lightning_model.SVAE
latent_dim: 2
encoder_hidden: [128]
decoder_hidden: [128]
classifier_hidden: [64]
# The SVAE loss (docs/concepts.md#the-svae-3, svae_lab.models.losses.LossConfig): α = alpha_factor × basis, basis
# one of none | n_train | n_batches.
#   authors' code (default): 0.01 × n_batches      paper §3.2: alpha_factor=0.1 alpha_basis=n_train
loss:
  sigma2: 0.5
  alpha_factor: 0.01
  alpha_basis: n_batches
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-4
  # One fused pass over the parameters per step instead of a dozen: the same Adam update, but
  # for svae_uni (35 M parameters) the default update costs as much memory traffic as the matmuls.
  fused: true
# Temperature scaling of the outputs, fitted on the validation runs after the test and reported
# beside the uncalibrated scores (svae_lab/evaluation/calibration.py): none | temperature.
calibrate: none
