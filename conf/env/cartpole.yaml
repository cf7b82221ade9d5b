defaults:
  - /schema/env@_here_

name: cartpole
id: CartPole-v1
threshold: 475      # gymnasium's reward_threshold
