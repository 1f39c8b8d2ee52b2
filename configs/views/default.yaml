# Each view keeps the coordinates the split leaves it (see copier_run/control/views.py).
split: default
