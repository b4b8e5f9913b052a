"""The supervised VAE (paper §3): `torch_model.SVAENetwork`, trained by `lightning_model.SVAE`."""
