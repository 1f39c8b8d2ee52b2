split: thirds
