"""The uni-modal SVAE baseline (paper appendix C): `torch_model.SVAEUniNetwork`, trained by
`lightning_model.SVAEUni`."""
