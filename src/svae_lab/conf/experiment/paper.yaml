# @package _global_
# The paper's protocol (§4.3, appendix C): the five methods with their appendix-C architectures
# (conf/model/*.yaml), Adam with a constant lr of 5e-4, batch 64, the balancing of §4.2
# (conf/robot/terrasentia.yaml), the simulated default benchmark, 10 weight seeds with the data
# split fixed (data.split_seed). Only what differs from the defaults is set here.
#   python -m svae_lab.train -m experiment=paper        (make reproduce)
hydra:
  sweeper:
    params:
      # svae_uni first: the longest jobs start first, so the parallel jobs end together.
      model: svae_uni,mlp,vae_mlp,svae,pca_mlr
      seed: range(10)
trainer:
  enable_progress_bar: false   # parallel jobs: one progress line per finished run instead
sweep_key: paper
skip_finished: true
