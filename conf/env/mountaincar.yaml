defaults:
  - /schema/env@_here_

name: mountaincar
id: MountainCar-v0
threshold: -110     # gymnasium's reward_threshold
