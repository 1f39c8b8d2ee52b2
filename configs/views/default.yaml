# Each view keeps the coordinates the split leaves it (see copier_run/views.py).
split: default
