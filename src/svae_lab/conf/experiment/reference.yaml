# @package _global_
# The authors' published training code (github tianchenji/Multimodal-SVAE: train.py,
# custom_dataset.py, utils/loss_fn.py), point by point, as config values on this platform
# (docs: "Parity with the authors' code"). What is not set here already matches it: Adam with a
# constant lr of 5e-4, batch 64, 30 epochs, α = 0.01 × training batches, the loss summed over the
# sample and averaged over the batch, PyTorch's default initialisation, a fresh shuffle per epoch,
# copies 3× untraversable / 2× row collision / 2× traversable with multiplicative noise
# (ranges 0.1, flags 0.4, wheel speeds unchanged).
#   python -m svae_lab.train -m experiment=reference     (the SVAE, 10 seeds; then the report)
#   python benchmarks/parity.py          (this protocol beside experiment=paper, ≥ 5 seeds each)
hydra:
  sweeper:
    params:
      model: svae
      seed: range(10)
robot:
  clip_m: 1.85                  # clip_thres = 1850 (mm)
data:
  val_fraction: 0.0             # no validation runs: they train on every run not tested
  sector_features: authors_flags  # detect_obstacles: 25 cm clearance flags, then the speeds
  standardize_x_l: false        # x_l enters the classifier as read
  augmentation: fixed           # the copies are drawn once, when the data set is read
  undersampling: stride         # normal: count % 7 == 0 over the files' normal steps
select_metric: null             # no model selection: the last epoch is tested
sweep_key: reference
skip_finished: true
