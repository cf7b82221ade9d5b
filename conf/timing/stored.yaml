# The reward is computed in the env at collection time and stored in the replay buffer.
name: stored
