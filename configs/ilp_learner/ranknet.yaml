# RankNet node selection learned by DAgger (copier_run/combinatorial/nodesel.py, ranknet.py).
hidden: [32, 32]        # experiment=sweep_ilp's choice on validation (results/tables/sweep_ilp.md): the paper's
                        # 2-layer network; the original code's 3 x 64 was 0.0104 against 0.0093 mean primal gap
learning_rate: 0.001
epochs: 50
patience: 5             # early stopping on the validation instances' oracle pairs (pair loss)
beta: 0.3
passes: 2               # DAgger passes per round; the round keeps the best of its starting model and
                        # each pass's model by pair accuracy on those pairs (bnb_view.select_model)
keep_start: false       # only the round's passes are candidates, not the model it started from (true: a
                        # round never ends worse by pair accuracy, and kept round 0 throughout: docs/mvc.md)
