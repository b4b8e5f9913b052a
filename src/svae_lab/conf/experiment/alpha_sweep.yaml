# @package _global_
# How the weight α of the classification term changes the SVAE (paper §3.2). The basis is `none`,
# so α = alpha_factor: on the default benchmark (≈ 4 900 balanced training samples, 77 batches)
# the authors' code's 0.01 × batches ≈ 0.8 and the paper's 0.1 · N ≈ 490.
#   python -m svae_lab.train -m experiment=alpha_sweep
#   python -m svae_lab.report --group-by model.loss.alpha_factor --name alpha_sweep
hydra:
  sweeper:
    params:
      model.loss.alpha_factor: 0.1,0.8,10,100,490
      seed: range(3)
model:
  loss:
    alpha_basis: none
trainer:
  enable_progress_bar: false
sweep_key: alpha_sweep
skip_finished: true
