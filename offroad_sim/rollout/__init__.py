"""Driving episodes, below both learning and evaluation: the :class:`Driver` protocol, the one
episode runner (:func:`run_driver`, :func:`run_episode`), the pilot and scripted drivers, the stack
-> driver resolution (:func:`make_driver`; policies register as drivers) and the worker pool
(:func:`run_jobs`, local processes or Ray)."""

from offroad_sim.rollout.driver import Driver, EpisodeRecord, ScriptedDriver, StepView
from offroad_sim.rollout.pilot import PilotDriver
from offroad_sim.rollout.pool import run_jobs
from offroad_sim.rollout.runner import run_driver, run_episode, summarize
from offroad_sim.rollout.stack import Stack, make_driver, register_driver, stack_from_dict

__all__ = [
    "Driver",
    "EpisodeRecord",
    "PilotDriver",
    "ScriptedDriver",
    "Stack",
    "StepView",
    "make_driver",
    "register_driver",
    "run_driver",
    "run_episode",
    "run_jobs",
    "stack_from_dict",
    "summarize",
]
