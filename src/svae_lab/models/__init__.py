"""The five failure-identification methods of the paper (docs/concepts.md).

Each method is a package `models/<method>/` with its plain network in `torch_model.py` (what is
exported) and the LightningModule that trains it in `lightning_model.py`; `networks.py` rebuilds a
network from its sizes and `state_dict`.
"""
