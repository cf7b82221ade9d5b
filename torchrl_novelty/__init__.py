"""Autoencoder novelty detection as an intrinsic reward for TorchRL.

Reference implementation of Kubovčik, Dirgová Luptáková and Pospíchal,
"Signal Novelty Detection as an Intrinsic Reward for Robotics", Sensors 2023.
"""

from torchrl_novelty.detectors import AutoEncoder, NoveltyDetector
from torchrl_novelty.modules import BoltzmannExploration, DuelingQNetwork, DuelingQValueActor
from torchrl_novelty.objectives import DualRewardDQNLoss, NoveltyDQNLoss, NoveltyLoss
from torchrl_novelty.target_updates import ForeachSoftUpdate
from torchrl_novelty.transforms import NoveltyReward

__all__ = [
    "AutoEncoder",
    "BoltzmannExploration",
    "DualRewardDQNLoss",
    "DuelingQNetwork",
    "DuelingQValueActor",
    "ForeachSoftUpdate",
    "NoveltyDQNLoss",
    "NoveltyDetector",
    "NoveltyLoss",
    "NoveltyReward",
]
__version__ = "0.1.0"
