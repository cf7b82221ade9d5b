name: acrobot
id: Acrobot-v1
threshold: -100     # gymnasium's reward_threshold
