# The pg learner for view B only; the other views keep learner=.
defaults:
  - /learner/pg@_here_
