# MuJoCo Hopper, continuous actions. Paper split: A drops the even indices, B the odd ones.
defaults:
  - /schema/env@_here_: control   # typed by copier_run/config.py EnvConfig
  - _self_

id: Hopper-v5
default_views: odd_even
lam: 0.01
