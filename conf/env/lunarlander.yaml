defaults:
  - /schema/env@_here_

name: lunarlander
id: LunarLander-v3  # v2 in the paper; gymnasium 1.x ships v3
threshold: 200      # gymnasium's reward_threshold
