split: first_second
