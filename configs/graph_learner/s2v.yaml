# S2V-DQN with demonstrations (copier_run/combinatorial/s2v.py); the original code's settings.
embed_dim: 64
rounds: 5
learning_rate: 0.0001
batch_size: 64
n_step: 5
target_every: 1000
eps_start: 1.0
eps_end: 0.05
eps_steps: 20000
margin: 0.8
demo_c: 0.2
demo_decay: 0.05
steps_per_round: 2000
bc_steps: 20            # gradient steps of behaviour cloning on the labelled covers (round 0)
