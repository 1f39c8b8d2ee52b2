"""Algorithm 1's order within an iteration: the diagnostics describe the policies after the update."""

from __future__ import annotations

from hydra import compose, initialize_config_dir

from copier_run.control import runner
from copier_run.cli import CONFIGS
from copier_run.families import make_plan


def test_diagnostics_see_the_updated_policies(tmp_path, monkeypatch):
    overrides = ["total_timesteps=1024", "learner.n_steps=64", "learner.n_envs=4", "eval_episodes=1",
                 f"results_dir={tmp_path}"]
    with initialize_config_dir(CONFIGS, version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    plan = make_plan(cfg, overrides)
    agents = runner.build_agents(plan)
    seen = []
    real = runner.view_diagnostics

    def spy(plan, sides):
        # the number of gradient updates each policy has had when its KL and entropy are measured
        seen.append({s.name: s.learner.model._n_updates for s in sides})
        return real(plan, sides)

    monkeypatch.setattr(runner, "view_diagnostics", spy)
    timing = {k: 0.0 for k in ("rollout", "buffer", "exchange", "update", "aux_loss", "diagnostics", "evaluation",
                               "checkpoint")}
    runner.iteration(plan, agents, 1, timing)
    runner.iteration(plan, agents, 2, timing)
    # pg makes one update per iteration: measured after it, the counts are 1 and then 2 (before it: 0, 1)
    assert seen == [{"A": 1, "B": 1}, {"A": 2, "B": 2}]
