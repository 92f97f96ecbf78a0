"""Octopus arms on a Ray cluster: rollouts over many actors and sharded competition evaluation.

Requires the ``ray`` extra (``pip install 'octopus-arm[ray]'``); docs/SCALING.md is the guide.

* :class:`OctopusArmRayVectorEnv` -- a Gymnasium ``VectorEnv`` of N arms over M actors, each
  actor an ``octopus serve`` on its node holding one batched session.
* :func:`evaluate_sharded` -- an evaluation suite's scenes (and many agents) split over Ray
  workers, each shard a real evaluation server writing the usual results log, merged into one
  log whose ``octopus evaluate-summary`` is that of a single-machine run.
"""

from ..evaluation import AgentCommand
from .evaluate import ShardedEvaluation, evaluate_sharded, run_shard
from .vector import OctopusArmRayVectorEnv, RayEnvError, split_envs

__all__ = [
    "OctopusArmRayVectorEnv",
    "RayEnvError",
    "split_envs",
    "evaluate_sharded",
    "run_shard",
    "ShardedEvaluation",
    "AgentCommand",
]
