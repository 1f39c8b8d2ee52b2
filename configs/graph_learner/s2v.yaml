# S2V-DQN with demonstrations (copier_run/combinatorial/s2v.py documents each key). The original code's
# settings (Dai et al. 2017, Hanjun-Dai/graph_comb_opt, code/s2v_mvc) unless a comment says otherwise;
# the departures were measured on the committed 100-200 validation graphs (docs/mvc.md, "The graph view").
embed_dim: 64
rounds: 5
reg_hidden: 32
msg_scale: mean_degree  # ours (the paper: unit); s2v.py says why
learning_rate: 0.0001   # 1e-5 (from a cloned network) was no better: every checkpoint of the round worse
batch_size: 48          # + demo_batch_size = the original's 64 transitions per update
demo_batch_size: 16     # DQfD's demonstration share of an update
n_step: 2
target_every: 1000
eps_start: 0.1          # DQfD's small epsilon: training starts from the cloned policy, not from scratch
eps_end: 0.01
eps_steps: 10000        # updates
buffer_size: 50000
warmup_episodes: 100    # random play before the first update (the original: 1000; the budget; 0, as DQfD,
                        # was no better on validation)
play_every: 10
play_episodes: 2        # per bout (the original: 10; the budget at 100-200 vertices)
select_every: 50        # updates between validation scores, cloning and DQN; the best network is kept (the
                        # original: 300). Checkpoints 50 updates apart differ by up to 0.1 of the label
                        # (cloning at bc_lr 1e-3: 1.013 .. 1.20), so a finer grid keeps a better one
margin: 0.8             # DQfD (Hester et al. 2018), in vertices
demo_c: 5.0             # chosen by experiment=sweep_mvc (make sweep-mvc; rule in its config), re-run with the
                        # round cloning and ilp_learner.keep_start=false below: CoPiEr Final's mean primal gap
                        # on the 30 validation graphs 0.0059 at 1, 0.0032 at 5 (results/tables/sweep_mvc.md;
                        # under the earlier learners 0.0044 at 1, 0.0067 at 5). DQfD's lambda_2 = 1
demo_decay: 0.05
bc_lr: 0.001            # ours (DQfD: 6.25e-5 over 750k steps); 3e-4 was worse on validation at this budget
                        # (best of 600 steps 1.0207, still swinging 1.03 .. 1.10) and no steadier
grad_clip: 10.0         # ours
steps_per_round: 2000   # DQN updates per co-training round
bc_steps: 800           # behaviour cloning steps on the labelled covers (round 0; about 80-140 s at 100-200)
round_bc_steps: ${.bc_steps}  # cloning steps on every demonstration so far before each later round's DQN
                        # (ours; 0 = none): how a received cover can move the kept network. With
                        # ilp_learner.keep_start=false, better than neither on seed 1's validation graphs
                        # (docs/mvc.md, "The exchange, made to move the views")
