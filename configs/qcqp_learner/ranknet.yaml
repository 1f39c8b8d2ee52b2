# RankNet node selection learned by DAgger for the QCQP view (copier_run/combinatorial/nodesel.py, ranknet.py).
hidden: [32, 32]        # chosen on the validation maps by experiment=sweep_path (results/tables/sweep_path.md)
learning_rate: 0.001
epochs: 50
patience: 5             # early stopping on the validation instances' oracle pairs (pair loss)
beta: 0.3
passes: 2               # (chosen with hidden) DAgger passes per round; the round keeps the best of its starting model and
                        # each pass's model by pair accuracy on those pairs (bnb_view.select_model)
keep_start: true        # the model a round starts from is one of its candidates (false: only the round's passes)
