split: full
