defaults:
  - /schema/env@_here_

name: acrobot
id: Acrobot-v1
threshold: -100     # gymnasium's reward_threshold and the paper's Table 3
# The authors' notebooks stopped Acrobot runs at -92 ("For 'Acrobot-v1' the threshold is -92"): with
# env.threshold=-92 our winning scores match the paper's -86.12 (benchmarks/results/winning_scores.md).
