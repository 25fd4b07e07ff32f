"""The stacked per-house LSTMs (envs/fast.py `HouseLSTMs`, the copies path and the `stacked`
backend) against each house's own torch LSTM and output layer, as CityLearn applies them."""

from types import SimpleNamespace

import pytest
import torch

from coordbench.envs.fast import HouseLSTMs


@pytest.mark.parametrize("wavefront", [True, False])
@pytest.mark.parametrize("layers", [1, 2, 3])
def test_every_house_and_copy_gets_what_its_own_lstm_gives(layers, wavefront):
    torch.manual_seed(layers)
    n, e, steps, f, hidden = 4, 3, 13, 6, 8  # CityLearn's vermont models: 2 layers of 8, 13 look-back hours
    houses = [SimpleNamespace(hidden_size=hidden, num_layers=layers,
                              l_lstm=torch.nn.LSTM(f, hidden, layers, batch_first=True), l_linear=torch.nn.Linear(hidden, 1))
              for _ in range(n)]
    x = torch.rand(n, e, steps, f)
    state = (torch.randn(layers, n, e, hidden), torch.randn(layers, n, e, hidden))
    out, (h, c) = HouseLSTMs(houses)(x, state, wavefront=wavefront)
    assert out.shape == (n, e) and h.shape == c.shape == (layers, n, e, hidden)
    with torch.no_grad():
        for i, house in enumerate(houses):
            # a house's copies are a batch of its module: (E, T, F) with state (layers, E, H)
            seq, (h_ref, c_ref) = house.l_lstm(x[i], (state[0][:, i].contiguous(), state[1][:, i].contiguous()))
            torch.testing.assert_close(out[i], house.l_linear(seq[:, -1])[:, 0], rtol=0, atol=1e-6)
            torch.testing.assert_close(h[:, i], h_ref, rtol=0, atol=1e-6)
            torch.testing.assert_close(c[:, i], c_ref, rtol=0, atol=1e-6)
    # the state moved: a stale or unchanged state would pass the output check only by luck
    assert (h - state[0]).abs().min() > 0


def test_the_path_follows_the_copies():
    houses = [SimpleNamespace(hidden_size=8, num_layers=2, l_lstm=torch.nn.LSTM(3, 8, 2, batch_first=True),
                              l_linear=torch.nn.Linear(8, 1)) for _ in range(2)]
    m = HouseLSTMs(houses)
    calls = []
    m._wavefront = lambda x, s: calls.append("wavefront")
    m._by_layer = lambda x, s: calls.append("by layer")
    for e in (1, HouseLSTMs.WAVEFRONT_BELOW - 1, HouseLSTMs.WAVEFRONT_BELOW, 64):
        m(torch.zeros(2, e, 13, 3), None)
    assert calls == ["wavefront", "wavefront", "by layer", "by layer"]
