# @package _global_
# The SVAE's latent size d (paper: 2, which makes the latent space and decoder grid viewable).
#   python -m svae_lab.train -m experiment=latent_sweep
#   python -m svae_lab.report --group-by model.latent_dim --name latent_sweep
hydra:
  sweeper:
    params:
      model.latent_dim: 2,4,8,16,32
      seed: range(3)
trainer:
  enable_progress_bar: false
sweep_key: latent_sweep
skip_finished: true
