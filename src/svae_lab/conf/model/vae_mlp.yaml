# The two-stage VAE+MLP baseline (paper appendix C; docs/concepts.md#the-baselines-4-appendix-c). The training code passes `task=`.
# Stage lengths: null → the trainer's max_epochs each; the Trainer runs their sum.
_target_: svae_lab.models.vae_mlp.lightning_model.VAEMLP
latent_dim: 2
encoder_hidden: [128]
decoder_hidden: [128]
classifier_hidden: [64]
vae_epochs: null
classifier_epochs: null
# σ² of the Gaussian likelihood (svae_lab.models.losses.LossConfig); the two stages have no α.
loss:
  sigma2: 0.5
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
