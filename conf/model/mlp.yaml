# The MLP baseline on [x_h, x_l] (paper appendix C, DESIGN.md §2). The training code passes `task=`.
_target_: svae_lab.models.mlp.MLP
hidden: [1024, 512, 512]
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-4
