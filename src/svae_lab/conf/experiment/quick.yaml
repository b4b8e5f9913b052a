# @package _global_
# The paper's protocol on a smaller budget, to check the whole pipeline in minutes on a CPU
# (make reproduce-quick): 3 seeds instead of 10, and svae_uni trains 5 epochs instead of 30.
# Everything else, including the precision (fp32), is as in experiment=paper.
defaults:
  - paper
hydra:
  sweeper:
    params:
      seed: range(3)
epochs_by_method:
  svae_uni: 5
sweep_key: quick
profile: "quick: 3 seeds instead of 10; svae_uni 5 epochs instead of 30; otherwise as paper"
