"""The MLP baseline (paper appendix C): `torch_model.MLPNetwork`, trained by
`lightning_model.MLP`."""
