# Algorithms 4-5: each view's visited states, labelled by its partners' action distributions.
mode: interactive
loss: kl
