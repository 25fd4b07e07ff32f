"""What the learners see: a normaliser fitted on training data must not blow up on the test period."""

import numpy as np
import torch

from coordbench import registry
from coordbench.agents.networks import Normalizer, scale_floor
from coordbench.agents.rollout import local_obs, random_policy, run_episode
from coordbench.envs import OBS_INDEX, OBS_NAMES, parallel_env


def test_normalizer_drops_constant_features_and_clips():
    x = torch.tensor([[[1.0, 5.0, 0.0]], [[3.0, 5.0, 0.0]], [[5.0, 5.0, 0.0]]])  # (T=3, A=1, F=3)
    norm = Normalizer(1, 3)
    norm.fit(x)
    assert norm.gain.tolist() == [[1.0, 0.0, 0.0]]
    z = norm.z(torch.tensor([[[5.0, -1000.0, 7.0]]]))
    assert z.tolist() == [[[1.0, 0.0, 0.0]]]  # std 2 around 3; the constant features read 0 whatever they hold
    far = norm(torch.tensor([[[3.0 + 2 * 40.0, 5.0, 0.0]]]))
    assert far[0, 0, 0].item() == Normalizer.CLIP  # 40 standard deviations out is clipped to 5
    norm.fit(x, torch.tensor([4.0, 3.0, 0.0]))  # a floor widens a narrower scale, never a constant's gain
    assert norm.scale.tolist() == [[4.0, 1.0, 1.0]] and norm.gain.tolist() == [[1.0, 0.0, 0.0]]
    norm.fit(x, torch.tensor([1.0, 0.0, 0.0]))
    assert norm.scale.tolist() == [[2.0, 1.0, 1.0]]
    assert scale_floor(["soc", "indoor_temp_c"], (20.0, 24.0)).tolist() == [0.0, 2.0]


def test_normalizer_keeps_the_range_training_fed_it_and_loads_a_model_saved_without_one():
    norm = Normalizer(2, 2)
    assert torch.isnan(norm.seen_lo).all() and torch.isnan(norm.seen_hi).all()  # nothing seen yet
    norm.fit(torch.tensor([[[100.0, 100.0]] * 2, [[-100.0, -100.0]] * 2]))  # statistics only, not training
    assert torch.isnan(norm.seen_lo).all()
    norm.see(torch.tensor([[1.0, 5.0], [0.0, 2.0]]))  # (A, F): one step
    norm.see(torch.tensor([[[-3.0, 5.0], [2.0, 2.0]], [[4.0, 6.0], [1.0, -1.0]]]))  # (C, A, F): two copies
    assert norm.seen_lo.tolist() == [[-3.0, 5.0], [0.0, -1.0]] and norm.seen_hi.tolist() == [[4.0, 6.0], [2.0, 2.0]]
    assert [a.tolist() for a in norm.arrays(slice(1, 2))[3:]] == [[[0.0, -1.0]], [[2.0, 2.0]]]
    old = {k: v for k, v in norm.state_dict().items() if k in ("loc", "scale", "gain")}  # saved before ranges
    again = Normalizer(2, 2)
    again.load_state_dict(old)
    assert torch.equal(again.scale, norm.scale) and torch.equal(again.gain, norm.gain)
    assert torch.isnan(again.seen_lo).all() and torch.isnan(again.seen_hi).all()
    again.load_state_dict(norm.state_dict())
    assert torch.equal(again.seen_lo, norm.seen_lo) and torch.equal(again.seen_hi, norm.seen_hi)


def test_january_warmup_normaliser_keeps_february_rbc_observations_in_range(data_dir):
    # The defect this guards against: r_k is constant within an episode, got unit scale from the
    # January warm-up, and read z = -38 in February on vermont25.
    train = parallel_env(district="vermont25", period="train")
    warm = []
    run_episode(train, random_policy(train, 0), on_step=lambda tr: warm.append(tr.obs))
    norm = Normalizer(train.n_buildings, len(OBS_NAMES))
    norm.fit(torch.stack(warm), scale_floor(OBS_NAMES, train.comfort_band))  # as the learners fit it
    assert (norm.gain[:, OBS_INDEX["reference_kwh"]] == 0).all()  # constant in January: not an input
    # The setpoint loop holds the warm-up's houses within about 0.6 K (std): without the floor of
    # half the band (2 K), the RBC's February read z = 7.7 on house 3 (27.1 degC).
    assert (norm.scale[:, OBS_INDEX["indoor_temp_c"]] == 2.0).all()

    test = parallel_env(district="vermont25", period="test")
    rbc = registry.get("rbc").make_config({}).build(test)
    obs, infos = test.reset()
    rbc.reset(test)
    feb = [local_obs(test, obs)]
    while test.agents:
        obs, _, _, _, infos = test.step(rbc.act(obs, infos))
        feb.append(local_obs(test, obs))
    z = norm.z(torch.stack(feb)).abs().amax(dim=(0, 1))  # per feature, over hours and houses
    worst = {name: round(float(v), 2) for name, v in zip(OBS_NAMES, z)}
    assert max(worst.values()) < 5, worst
    assert np.isfinite(list(worst.values())).all()
