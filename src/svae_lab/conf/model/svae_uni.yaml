# The uni-modal SVAE baseline (paper appendix C; docs/concepts.md#the-baselines-4-appendix-c). The training code passes `task=`.
_target_: svae_lab.models.svae_uni.lightning_model.SVAEUni
latent_dim: 128
encoder_hidden: [2048, 1024]
decoder_hidden: [1024, 2048]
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
# x_l in the uni-modal input as the paper has it (m/s, sector means of the normalised scan), not
# standardised: docs/results/benchmarks.md#why-its-x_l-is-in-the-papers-units; `standardised` is the old input.
x_l_units: paper
# true (the default): the first encoder layer without the six repeated blocks (1 086 inputs
# instead of 7 560), the same layer and the same Adam steps in real arithmetic but rounded
# differently, so seeded results differ from the literal layer's (false); over the paper's 10
# seeds every Table 1 column moved by less than its seed-to-seed spread (docs/results/benchmarks.md#its-speed-the-folded-first-layer).
fold_repeated_input: true
# Temperature scaling of the outputs, fitted on the validation runs after the test and reported
# beside the uncalibrated scores (svae_lab/evaluation/calibration.py): none | temperature.
calibrate: none
