"""svae_uni's network: the folded first layer is the linear layer on the repeated input (same
output, same Adam steps, in float64 to the last digits); x_l is repeated in the paper's units."""

import functools

import pytest
import torch
from torch import nn

from svae_lab.models.networks import load_network, network_spec
from svae_lab.models.svae_uni.lightning_model import SVAEUni
from svae_lab.models.svae_uni.torch_model import RepeatedInputLinear, SVAEUniNetwork
from svae_lab.models.task import TaskSpec

N_BEAMS, N_LOW_DIM, OUT = 40, 3, 16


@pytest.fixture(autouse=True)
def float64():
    """Build and compute in float64, so that what real arithmetic makes equal shows as equal."""
    previous = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        yield
    finally:
        torch.set_default_dtype(previous)


def repeated(x_h: torch.Tensor, x_l: torch.Tensor) -> torch.Tensor:
    return torch.cat([x_h, x_l.repeat_interleave(N_BEAMS, dim=1)], dim=1)


def layers(seed: int = 0) -> tuple[RepeatedInputLinear, nn.Linear]:
    """The folded layer and the unfolded `nn.Linear`, each initialised from `seed`."""
    torch.manual_seed(seed)
    folded = RepeatedInputLinear(N_BEAMS, N_LOW_DIM, OUT)
    torch.manual_seed(seed)
    unfolded = nn.Linear(N_BEAMS * (1 + N_LOW_DIM), OUT)
    return folded, unfolded


def inputs(seed: int, batch: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    x_h = torch.rand(batch, N_BEAMS, generator=generator, dtype=torch.float64)
    return x_h, torch.randn(batch, N_LOW_DIM, generator=generator, dtype=torch.float64)


def test_folded_layer_starts_as_the_seeded_linear_layer_on_the_repeated_input() -> None:
    folded, unfolded = layers()
    x_h, x_l = inputs(1)
    expected = unfolded(repeated(x_h, x_l))
    torch.testing.assert_close(folded(x_h, x_l), expected, rtol=1e-12, atol=1e-12)
    unfolded_again = nn.functional.linear(repeated(x_h, x_l), folded.unfolded_weight(), folded.bias)
    torch.testing.assert_close(unfolded_again, expected, rtol=1e-12, atol=1e-12)
    # The x_h columns and the bias are the drawn ones, bit for bit.
    assert torch.equal(folded.scan_weight, unfolded.weight[:, :N_BEAMS])
    assert torch.equal(folded.bias, unfolded.bias)


def test_folded_layer_takes_the_same_adam_steps_as_the_unfolded_layer() -> None:
    folded, unfolded = layers()
    optimisers = [torch.optim.Adam(layer.parameters(), lr=1e-2) for layer in (folded, unfolded)]
    target = torch.randn(8, OUT, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    for step in range(20):
        x_h, x_l = inputs(10 + step)
        for layer, optimiser in zip((folded, unfolded), optimisers, strict=True):
            out = layer(x_h, x_l) if layer is folded else layer(repeated(x_h, x_l))
            loss = (out.tanh() - target).pow(2).sum()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    x_h, x_l = inputs(99)
    after = unfolded(repeated(x_h, x_l))
    torch.testing.assert_close(folded(x_h, x_l), after, rtol=1e-9, atol=1e-9)
    # The training moved the layer (the equality above is not the initial one).
    assert (after - layers()[1](repeated(x_h, x_l))).abs().max() > 0.1


@pytest.mark.parametrize("encoder_hidden", [[32, 16], [24]])
def test_seeded_network_is_the_same_function_folded_or_not(encoder_hidden: list[int]) -> None:
    networks = []
    for fold in (True, False):
        torch.manual_seed(0)
        networks.append(
            SVAEUniNetwork(
                N_BEAMS,
                N_LOW_DIM,
                4,
                latent_dim=3,
                encoder_hidden=encoder_hidden,
                decoder_hidden=[16],
                classifier_hidden=[8],
                fold_repeated_input=fold,
            )  # fmt: skip
        )
    folded, unfolded = networks
    x_h, x_l = inputs(3)
    for a, b in zip(folded.encode(x_h, x_l), unfolded.encode(x_h, x_l), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    # After the first layer the random stream is the same: the later layers are bit-identical.
    assert torch.equal(folded.decoder.net[0].weight, unfolded.decoder.net[0].weight)
    assert torch.equal(folded.classifier[0].weight, unfolded.classifier[0].weight)


def test_x_l_is_repeated_in_the_paper_units_and_its_statistics_travel_with_the_weights() -> None:
    mean, std = [0.3, 0.3, 0.6], [0.07, 0.08, 0.2]
    task = TaskSpec(N_BEAMS, N_LOW_DIM, ["a", "b"], 1.8, 64, 1, x_l_mean=mean, x_l_std=std)
    optimizer = functools.partial(torch.optim.Adam, lr=1e-3)
    model = SVAEUni(task, optimizer, latent_dim=2, encoder_hidden=[8], decoder_hidden=[8])
    raw = torch.tensor([[0.35, 0.25, 0.9]])
    standardised = (raw - torch.tensor(mean)) / torch.tensor(std)
    x = model.network.uni_modal_input(torch.zeros(1, N_BEAMS), standardised)
    blocks = x[0, N_BEAMS:].reshape(N_LOW_DIM, N_BEAMS)
    torch.testing.assert_close(blocks, raw.T.expand(N_LOW_DIM, N_BEAMS))
    rebuilt = load_network(network_spec(model.network), model.network.state_dict())
    torch.testing.assert_close(rebuilt.input_x_l(standardised), raw)
    old = SVAEUni(task, optimizer, latent_dim=2, encoder_hidden=[8], decoder_hidden=[8],
                  x_l_units="standardised")  # fmt: skip
    assert torch.equal(old.network.input_x_l(standardised), standardised)


def test_bad_settings_name_the_config_key() -> None:
    with pytest.raises(ValueError, match="model.x_l_units"):
        SVAEUniNetwork(N_BEAMS, N_LOW_DIM, 2, x_l_units="metres")
    with pytest.raises(ValueError, match="model.fold_repeated_input"):
        SVAEUniNetwork(N_BEAMS, N_LOW_DIM, 2, fold_repeated_input="yes")
    with pytest.raises(ValueError, match="expected 3 means"):
        SVAEUniNetwork(N_BEAMS, N_LOW_DIM, 2).set_x_l_statistics([0.0], [1.0])
