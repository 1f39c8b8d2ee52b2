# The ppo learner for view A only; the other views keep learner=.
defaults:
  - /learner/ppo@_here_
