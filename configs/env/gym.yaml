# Any gymnasium id with a flat Box observation: copier-run env=gym env.id=Pendulum-v1
defaults:
  - /schema/env@_here_: control   # typed by copier_run/config.py EnvConfig
  - _self_

id: ???
default_views: odd_even
lam: 0.1
