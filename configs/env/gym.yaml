# Any gymnasium id with a flat Box observation: copier-run env=gym env.id=Pendulum-v1
id: ???
default_views: odd_even
lam: 0.1
