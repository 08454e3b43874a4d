import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import pytest


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A factory: ``tiny_checkpoint(model, ants, sim[, pooling, action_dist])`` trains one PPO iteration of a narrow
    model (width 16, 2 heads) on 4 worlds of ``sim`` with ``ants`` ants and returns the path of
    its checkpoint; each distinct request is trained once per test session."""
    from nets.config import ModelConfig
    from ppo.config import PPOConfig
    from ppo.train import TrainArgs, train

    root = tmp_path_factory.mktemp("tiny_runs")
    made: dict[tuple, str] = {}

    def make(model: str, ants: int, sim, pooling: str = "attention", action_dist: str = "gaussian") -> str:
        key = (model, ants, repr(sim), pooling, action_dist)
        if key not in made:
            run = f"{model}-{len(made)}"
            net = ModelConfig(model=model, pooling=pooling, width=16, heads=2, mlp_width_per_ant=8, action_dist=action_dist)
            train(TrainArgs(net=net, ants=str(ants),
                            worlds=4, iterations=1, run=run, logdir=str(root), compile=False,
                            ppo=PPOConfig(steps_per_env=2, epochs=1, minibatches=1), sim=sim))
            made[key] = str(root / run / "latest.pt")
        return made[key]

    return make
