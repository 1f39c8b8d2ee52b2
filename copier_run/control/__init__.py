"""The control family (Section 6.1; Algorithms 3-5): views of a gymnasium state, SB3 learners with
the auxiliary KL or behaviour-cloning loss, the exchange of visited states, the iteration runner."""
