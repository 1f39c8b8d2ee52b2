# RankNet node selection learned by DAgger (copier_run/combinatorial/nodesel.py, ranknet.py).
hidden: [64, 64, 64]    # the original code; the paper says a 2-layer network
learning_rate: 0.001
epochs: 50
patience: 5
beta: 0.3
passes: 2
