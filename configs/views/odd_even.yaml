split: odd_even
