# Acrobot swing-up, discrete actions. Paper split: A drops coordinate 0, B drops coordinate 1.
defaults:
  - /schema/env@_here_: control   # typed by copier_run/config.py EnvConfig
  - _self_

id: Acrobot-v1
default_views: first_second
lam: 0.003
