# MuJoCo Hopper, continuous actions. Paper split: A drops the even indices, B the odd ones.
id: Hopper-v5
default_views: odd_even
lam: 0.01
