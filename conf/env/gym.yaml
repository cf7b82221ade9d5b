# Any gymnasium env with a 1-D Box observation and Discrete actions:
#   python run.py env=gym env.id=CartPole-v0 env.threshold=195
defaults:
  - /schema/env@_here_

name: gym
id: ???
threshold: null     # null: gymnasium's reward_threshold for env.id
