"""The two-stage VAE+MLP baseline (paper appendix C): the SVAE's network
(`svae_lab.models.svae.torch_model.SVAENetwork`) trained in two stages by
`lightning_model.VAEMLP`."""
