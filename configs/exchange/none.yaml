mode: none
loss: kl
