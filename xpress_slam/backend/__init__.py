"""The SLAM back-end: loop verification, the loop-closure stage and the gtsam pose graph (pure maths)."""

from .config import BackendConfig, KeyframeConfig, LoopCandidateConfig, PoseGraphConfig, VerificationConfig
from .loop_closure import LoopCandidate, LoopClosure, LoopConstraint
from .pose_graph import OptimizationResult, PoseGraph, chain_graph
from .verification import KeyframeData, LoopVerifier, VerificationResult, yaw_hypotheses

__all__ = ["BackendConfig", "KeyframeConfig", "KeyframeData", "LoopCandidate", "LoopCandidateConfig", "LoopClosure",
           "LoopConstraint", "LoopVerifier", "OptimizationResult", "PoseGraph", "PoseGraphConfig",
           "VerificationConfig", "VerificationResult", "chain_graph", "yaw_hypotheses"]
