# @package _global_
# The width of the SVAE's encoder (one hidden layer; the decoder mirrors it; paper: 128).
#   python -m svae_lab.train -m experiment=arch_sweep
#   python -m svae_lab.report --group-by model.encoder_hidden --name arch_sweep
hydra:
  sweeper:
    params:
      model.encoder_hidden: "[32],[64],[128],[256],[512]"
      seed: range(3)
model:
  decoder_hidden: ${model.encoder_hidden}
trainer:
  enable_progress_bar: false
sweep_key: arch_sweep
skip_finished: true
