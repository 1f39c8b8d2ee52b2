# Algorithm 2: the view with the higher sampled return hands its trajectories to the other(s).
mode: trajectory
loss: bc
