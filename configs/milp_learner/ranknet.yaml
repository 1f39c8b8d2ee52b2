# RankNet node selection learned by DAgger for the MILP view (copier_run/combinatorial/nodesel.py, ranknet.py).
hidden: [64, 64, 64]    # the MVC ILP view's network (the original code)
learning_rate: 0.001
epochs: 50
patience: 5
beta: 0.3
passes: 2
