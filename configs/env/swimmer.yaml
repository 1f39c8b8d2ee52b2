# MuJoCo Swimmer, continuous actions. Paper split: A drops the even indices, B the odd ones.
id: Swimmer-v5
default_views: odd_even
lam: 0.1
