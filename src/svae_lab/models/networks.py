"""Rebuild a method's plain network from a JSON of its sizes and its `state_dict`: no pickle.

    network = read_network("model/")              # network.json + network.pt, as a run logs them
    network = load_network(spec, state_dict)      # the same from objects in memory

`network.json` is `{"network": <kind>, "sizes": {...}}` (`network_spec`): the kind names the
class in `NETWORKS` and the sizes are its constructor's arguments. `network.pt` holds the
network's `state_dict`, plain tensors, read with `torch.load(..., weights_only=True)`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from svae_lab.models.components import Network
from svae_lab.models.mlp.torch_model import MLPNetwork
from svae_lab.models.pca_mlr.torch_model import PCAMLRNetwork
from svae_lab.models.svae.torch_model import SVAENetwork
from svae_lab.models.svae_uni.torch_model import SVAEUniNetwork

NETWORKS: dict[str, type[Network]] = {
    network.kind: network for network in (SVAENetwork, SVAEUniNetwork, MLPNetwork, PCAMLRNetwork)
}
"""Network classes by kind (vae_mlp trains an `SVAENetwork`, so its kind is `svae`)."""

SPEC_FILE, WEIGHTS_FILE = "network.json", "network.pt"


def network_spec(network: Network) -> dict[str, Any]:
    """The JSON that rebuilds `network` (without its weights)."""
    return {"network": network.kind, "sizes": network.sizes()}


def build_network(spec: Mapping[str, Any], origin: str = "network spec") -> Network:
    """A freshly initialised network of `spec` (`network_spec`'s output).

    Raises:
        ValueError: naming `origin` and the field, for an unknown kind or wrong sizes.
    """
    if not isinstance(spec, Mapping):
        raise ValueError(f"{origin}: must be an object {{network, sizes}}, got {spec!r}")
    kind = spec.get("network")
    if kind not in NETWORKS:
        raise ValueError(f"{origin}: network: unknown kind {kind!r}; known: {sorted(NETWORKS)}")
    sizes = spec.get("sizes")
    if not isinstance(sizes, Mapping):
        raise ValueError(f"{origin}: sizes: must be a mapping of constructor arguments")
    try:
        return NETWORKS[kind](**sizes)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{origin}: sizes: {error}") from None


def load_network(
    spec: Mapping[str, Any], state_dict: Mapping[str, torch.Tensor], origin: str = "network spec"
) -> Network:
    """The network of `spec` holding the weights of `state_dict`, in evaluation mode."""
    network = build_network(spec, origin)
    try:
        network.load_state_dict(state_dict, strict=True)
    except RuntimeError as error:  # missing, unexpected or mis-shaped tensors, each named
        raise ValueError(f"{origin}: the weights do not fit these sizes: {error}") from None
    return network.eval()


def save_network(network: Network, directory: str | Path) -> None:
    """Write `network.json` (its spec) and `network.pt` (its `state_dict`) into `directory`."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / SPEC_FILE).write_text(json.dumps(network_spec(network), indent=2) + "\n")
    state = {name: value.detach().cpu() for name, value in network.state_dict().items()}
    torch.save(state, directory / WEIGHTS_FILE)


def read_network(directory: str | Path) -> Network:
    """The network saved by `save_network` in `directory`; nothing is unpickled."""
    directory = Path(directory)
    spec_path = directory / SPEC_FILE
    try:
        spec = json.loads(spec_path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{spec_path}: not a network spec: {error}") from None
    state_dict = torch.load(directory / WEIGHTS_FILE, map_location="cpu", weights_only=True)
    return load_network(spec, state_dict, origin=str(spec_path))
