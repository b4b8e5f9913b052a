"""The PCA+MLR baseline (paper appendix C): `torch_model.PCAMLRNetwork`, a linear module, fitted
by `lightning_model.PCAMLR` under the same Trainer as the other methods."""
