# The reward is recomputed from ("next", "observation") on every sampled batch.
name: update
