# The paper's agent (Kubovcik et al., Sensors 2023, Table 2). Every knob is a CLI override:
#   python run.py env=acrobot reward=dual reward.beta=0.5 agent.lr=1e-3
defaults:
  - schema/config@_here_   # the keys and their types: torchrl_novelty/app/schema.py
  - env: mountaincar
  - reward: intrinsic
  - novelty: autoencoder
  - timing: update
  - _self_

seed: 0
seeds: null           # a list of seeds trained in one process, each in its own run dir seed_<s>/ (then seed is unused)
slots: null           # with seeds: how many train at once (null: all); a finished seed's slot takes the next
device: cpu
threads: 1            # torch threads per run; 1 lets two runs share two cores
resume: null          # a run dir to continue from its last.pt (with its own config; budget.* given here apply); auto: this run's own dir if it has one

stop: first_win       # first_win (the paper's) | greedy_solved: train on past the first win, within the budget,
                      # until a greedy evaluation's mean is above the threshold (needs eval.every)

budget:
  max_episodes: 2000  # the paper's "Epochs"
  max_frames: null    # optional cap on env frames

agent:
  hidden: [512, 256]
  lr: 3.0e-4
  grad_clip: 1.0      # global gradient-norm clip
  tau: 0.01           # soft target update per gradient step
  gamma: 0.99
  double_dqn: false
  loss_function: smooth_l1   # l2 | smooth_l1 | logcosh (the authors' Keras code)
  huber_delta: 1.0           # smooth_l1: the TD error past which a sample's gradient stops growing
  target_init: copy          # copy | independent (the authors' code: a separately initialised target)

buffer:
  size: 1000000
  batch_size: 256     # training starts once the buffer holds this many transitions

collector:
  frames_per_batch: 1       # env frames collected between updates
  updates_per_batch: null   # gradient steps per collected batch; null = frames_per_batch (one per frame)

exploration:
  init_temperature: 1.0
  min_temperature: 0.01
  decay: 1.0e-5       # temperature decrement per env frame

perf:
  fused_adam: true    # one fused kernel per Adam step (same update rule, ~3x faster on CPU)
  precision: fp32     # fp32 | bf16 (autocast of the networks' forward passes in the updates; losses in fp32)
                      # | bf16_large (bf16 matmuls only in layers of >= 64k weights, on batches of >= 128 rows)
  compile: false      # torch.compile of the Q-network and the detector (inductor: needs a C++ compiler)

logger:
  backend: csv        # csv | tensorboard | wandb (offline) | mlflow | none
  progress: true      # tqdm progress bar
  checkpoint_every: 100   # episodes between resumable checkpoints (0: only at exit)

eval:                 # greedy evaluation during training, on its own env and seeds: training is unchanged by it
  every: 10000        # env frames between evaluations; null: none
  episodes: 10        # greedy episodes per evaluation
  confirm_episodes: 100   # an evaluation above the threshold makes the run greedy-solved only if as many more
                          # held-out greedy episodes (gymnasium's 100) average above it too; null: it alone does

hydra:
  job:
    chdir: false
    config:
      override_dirname:  # a job's dir, without the keys that continue it: the same dir on a re-launch
        exclude_keys: [resume, budget.max_episodes, budget.max_frames, logger.progress]
  run:  # with microseconds: two runs started in the same second get two dirs; a resume's: inside its run's dir
    dir: "${run_dir:${resume},'outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}_${env.name}_${reward.mode}_${timing.name}_seed${seed}','${now:%Y-%m-%d_%H-%M-%S}'}"
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
