# The ppo learner for view B only; the other views keep learner=.
defaults:
  - /learner/ppo@_here_
