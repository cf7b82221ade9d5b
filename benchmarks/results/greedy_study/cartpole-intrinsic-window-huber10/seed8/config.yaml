env:
  name: cartpole
  id: CartPole-v1
  threshold: 475.0
reward:
  mode: intrinsic
  beta: 1.0
  gamma_intrinsic: 0.99
  intrinsic_episodic: true
novelty:
  name: autoencoder
  normalize_obs: false
  lr: 0.0003
  grad_clip: 1.0
  max_reward: 6.0
  stats_window: 25600
  hidden:
  - 128
  - 64
  - 32
  - 16
  latent_size: null
timing:
  name: update
  score_next_state: true
  detector_step_first: false
seed: 8
seeds: null
slots: null
device: cpu
threads: 1
resume: null
stop: greedy_solved
budget:
  max_episodes: 2000
  max_frames: 50000
agent:
  hidden:
  - 512
  - 256
  lr: 0.0003
  grad_clip: 1.0
  tau: 0.01
  gamma: 0.99
  double_dqn: false
  loss_function: smooth_l1
  huber_delta: 10.0
  target_init: copy
buffer:
  size: 1000000
  batch_size: 256
collector:
  frames_per_batch: 1
  updates_per_batch: null
exploration:
  init_temperature: 1.0
  min_temperature: 0.01
  decay: 1.0e-05
perf:
  fused_adam: true
  precision: fp32
  compile: false
logger:
  backend: none
  progress: false
  checkpoint_every: 100
eval:
  every: 5000
  episodes: 10
  confirm_episodes: 100
