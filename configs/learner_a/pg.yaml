# The pg learner for view A only; the other views keep learner=.
defaults:
  - /learner/pg@_here_
