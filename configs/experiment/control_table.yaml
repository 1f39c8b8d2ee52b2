# @package _global_
# The paper's control table (Appendix) and Figure 4: env x method x seed as one Hydra multirun.
#   copier-run experiment=control_table                       # joblib, both local cores
#   copier-run experiment=control_table hydra/launcher=submitit_slurm hydra.launcher.partition=...
# Budget: the paper does not state its own. garage's VPG benchmark used 2048 steps per iteration
# for 250 iterations, about 512k env steps per compared policy, so total_timesteps=512000 here
# (CoPiEr: 256k per view; single: 512k per view; union and full: 512k).
# Evaluation every 25 iterations (10 points per curve) keeps evaluation a small share of the time;
# each evaluation records the greedy and the sampled-action return. Seeds 0-9 are reported; the
# settings tuned for it (env.lam, Swimmer's env.learner) were chosen on seeds 100-102
# (experiment=sweep_lam, experiment=sweep_swimmer).
defaults:
  - override /hydra/launcher: joblib

total_timesteps: 512000
results_dir: results/control
eval_every: 25
eval_episodes: 10
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env: acrobot,swimmer,hopper
      method: copier,single,union,full
      seed: 0,1,2,3,4,5,6,7,8,9
  launcher:
    n_jobs: 2   # one job per core, one torch thread per job (torch_threads=1)
