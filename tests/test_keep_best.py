"""`keep_best`: a learner ends with its scored policy of the best protocol return on the training
period (selection on the training period only), restored exactly, for seeds trained together too."""

import pytest

from coordbench import registry
from coordbench.agents.rollout import evaluate_policy
from coordbench.budgets import get_budget
from coordbench.envs import parallel_env
from coordbench.runner import env_options, reward_config


def _env(cfg):
    opts = env_options(cfg)
    return parallel_env(district="vermont3", period="train", hvac_action=opts["hvac_action"],
                        reward=reward_config(opts))


@pytest.mark.parametrize("name", ["isac_tuned", "mappo"])
def test_the_kept_policy_is_the_scored_one_with_the_best_protocol_return(name, data_dir):
    cfg = registry.get(name).make_config({"keep_best": True, "eval_every": 4})
    env = _env(cfg)
    learner = cfg.build(env)
    learner.fit(env, budget=get_budget("smoke"), seed=0)
    scored = {r["episode"]: r["jan_protocol_return"] for r in learner.history if "jan_protocol_return" in r}
    assert sorted(scored) == [3, 7, 11, 15, 19]
    kept = max(scored, key=scored.get)
    assert learner.history[-1]["kept_episode"] == kept and learner.history[-1]["kept_jan_protocol_return"] == scored[kept]
    learner.reset(env)
    # the frozen policy now scores what it scored after episode `kept`, to the float
    assert evaluate_policy(env, learner.actions)["protocol_return"] == pytest.approx(scored[kept], rel=1e-9)


def test_seeds_trained_together_each_keep_their_own_best(data_dir):
    cfg = registry.get("isac_tuned").make_config({"keep_best": True, "eval_every": 4})
    envs = [_env(cfg) for _ in range(2)]
    group = cfg.build_seeds(envs)
    group.fit_seeds(envs, budget=get_budget("smoke"), seeds=[0, 1])
    kept = []
    for i, env in enumerate(envs):
        scored = {r["episode"]: r["jan_protocol_return"] for r in group.histories[i] if "jan_protocol_return" in r}
        best = max(scored, key=scored.get)
        assert group.histories[i][-1]["kept_episode"] == best
        one = group.seed_view(i, env)
        one.reset(env)
        assert evaluate_policy(env, one.actions)["protocol_return"] == pytest.approx(scored[best], rel=1e-9)
        kept.append(best)
    print("kept episodes", kept)


def test_keep_best_needs_scores(data_dir):
    for name in ("isac", "mappo"):
        with pytest.raises(ValueError, match="keep_best chooses among the policies scored"):
            registry.get(name).make_config({"keep_best": True, "eval_every": 0})
        with pytest.raises(ValueError, match="keep_best.* bool"):
            registry.get(name).make_config({"keep_best": "yes"})
