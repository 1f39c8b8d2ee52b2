# The a2c learner for view A only; the other views keep learner=.
defaults:
  - /learner/a2c@_here_
