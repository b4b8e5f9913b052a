# The MLP baseline on [x_h, x_l] (paper appendix C; docs/concepts.md#the-baselines-4-appendix-c). The training code passes `task=`.
_target_: svae_lab.models.mlp.lightning_model.MLP
hidden: [1024, 512, 512]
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
