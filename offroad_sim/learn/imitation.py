"""Warm start from the pilot: demonstrations, DAgger and behaviour cloning (a short torch loop).

The expert is the pilot on oracle labels (always at hand in a simulator). It drives, or labels the
states a learner drives into (DAgger: the learner acts with probability ``1 - beta``), while the
observation recorded is the *policy's* (label maps from the policy's perception, state), so a policy
cloned on predicted labels learns to act on what it will see. Every episode runs through the one
episode runner (:func:`~offroad_sim.rollout.runner.run_driver`) in the worker pool.

No maintained imitation library fits the pinned versions here (``imitation`` 1.x pins Gymnasium
0.29 and SB3 2.2), so behaviour cloning is a few lines of torch on the SB3 policy itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from offroad_sim.envs import ENV_ID
from offroad_sim.envs.segmentation_obs import (
    ObservationSpec,
    PolicyObservation,
    check_dict_space,
    resolve_segmenter,
    segment,
)
from offroad_sim.io import atomic_write
from offroad_sim.learn.policy import LoadedPolicy, load_policy
from offroad_sim.perception.runtime.segmenter import start_episode
from offroad_sim.rollout import Stack, make_driver, run_driver, run_jobs
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD

GAMMA = 0.99  # discount of the value targets (PPO's default)
BRAKE_HORIZON_STEPS = 10  # 1 s at the env's 10 Hz control rate: the approach before an expert brake
BRAKE_BELOW = -0.2  # an expert throttle_brake below this is a brake


def coast_light_brakes(actions: np.ndarray) -> np.ndarray:
    """Expert actions with the light brakes (``throttle_brake`` in (BRAKE_COMMAND_THRESHOLD, 0):
    the pilot holding its speed, never a braking onset) replaced by coasting (0).

    The pilot's commands are bimodal: a quarter of its pairs are such light brakes, its real brakes
    are -0.5 or harder. A clone regressing onto -0.05 crosses the onset threshold (-0.1) with small
    errors, and each crossing is a phantom brake; onto 0 it has the whole margin.
    """
    out = np.array(actions, np.float32, copy=True)
    light = (out[:, 1] < 0.0) & (out[:, 1] > BRAKE_COMMAND_THRESHOLD)
    out[light, 1] = 0.0
    return out


def expert_stack(rig: str = "ideal") -> Stack:
    """The expert under ``rig``: the default pilot on ground-truth labels, sensing as the learner's env."""
    return Stack("expert", perception="oracle", rig=rig)


EXPERT = expert_stack()  # the pilot on ground-truth labels, exact sensing


@dataclass
class Demonstrations:
    """Observation/expert-action pairs and the discounted return from each step (value targets).

    Attributes:
        obs: ``{key: (N, ...) array}`` in the policy's observation layout.
        actions: (N, 2) float32 expert actions.
        returns: (N,) float32 discounted return of the env's reward from each step.
        episode: (N,) int32 episode index of each pair.
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    returns: np.ndarray
    episode: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)

    @classmethod
    def concat(cls, parts: list[Demonstrations]) -> Demonstrations:
        parts = [p for p in parts if len(p)]
        return cls(
            obs={k: np.concatenate([p.obs[k] for p in parts]) for k in parts[0].obs},
            actions=np.concatenate([p.actions for p in parts]),
            returns=np.concatenate([p.returns for p in parts]),
            episode=renumber_episodes([p.episode for p in parts]),
        )

    def save(self, path: str | Path) -> Path:
        arrays = {f"obs_{k}": v for k, v in self.obs.items()}
        return atomic_write(
            path,
            lambda p: np.savez_compressed(
                p.open("wb"), actions=self.actions, returns=self.returns, episode=self.episode, **arrays
            ),
        )

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        with np.load(path) as z:
            obs = {k[4:]: z[k] for k in z.files if k.startswith("obs_")}
            return cls(obs, z["actions"], z["returns"], z["episode"])


def discounted(rewards: np.ndarray, gamma: float = GAMMA) -> np.ndarray:
    """Discounted return from each step of one episode."""
    out = np.zeros(len(rewards), np.float32)
    acc = 0.0
    for i in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[i]) + gamma * acc
        out[i] = acc
    return out


class ImitationDriver:
    """Drives with the expert (oracle pilot) or, with probability ``1 - beta`` per step, the learner,
    and records the policy observation with the expert's action at every step."""

    def __init__(
        self, spec: ObservationSpec, perception: str, learner: LoadedPolicy | None = None,
        beta: float = 1.0, seed: int = 0, perception_config: str | None = None, rig: str = "ideal",
    ) -> None:  # fmt: skip
        self.spec, self.learner, self.beta = spec, learner, beta
        self.name = f"imitation/{perception}/beta{beta:g}"
        self.expert = make_driver(expert_stack(rig))
        self.segmenter = resolve_segmenter(perception, perception_config)
        self._rng = np.random.default_rng(seed)
        self.builder: PolicyObservation | None = None
        self.obs: list[dict[str, np.ndarray]] = []
        self.actions: list[np.ndarray] = []

    def reset(self, env: gym.Env) -> None:
        self.expert.reset(env)
        start_episode(self.segmenter, int(env.unwrapped.world_seed))  # an error model's stream
        self.builder = PolicyObservation(self.spec, check_dict_space(env.observation_space, "demonstrations"))
        self.obs, self.actions = [], []

    def act(self, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        seg = segment(self.segmenter, obs)
        pobs = self.builder.observe(seg, obs)
        expert = np.asarray(self.expert.act(env, obs, info), np.float32)
        self.obs.append(pobs)
        self.actions.append(expert)
        if self.learner is not None and self._rng.random() >= self.beta:
            return self.learner.act(pobs)
        return expert


_WORKER: dict[str, Any] = {}  # a pool worker's envs and policies, kept across its jobs


def worker_env(scenario: str, camera_px: int, rig: str) -> gym.Env:
    """This worker's ``dict`` env of ``scenario`` at ``camera_px`` under ``rig`` (made once)."""
    key = f"env/{scenario}/{camera_px}/{rig}"
    if key not in _WORKER:
        _WORKER[key] = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=camera_px,
                                camera_height=camera_px, rig=rig)  # fmt: skip
    return _WORKER[key]


def worker_policy(folder: str) -> LoadedPolicy:
    """This worker's loaded policy ``folder`` (loaded once)."""
    key = f"policy/{folder}"
    if key not in _WORKER:
        _WORKER[key] = load_policy(folder)
    return _WORKER[key]


def drive_entry(env: gym.Env, driver, job: dict[str, Any], on_step=None):
    """One training episode of ``job`` (``seed``, optional ``case`` and ``stop_patience_s``): its case
    world starting at the case's speed, if any, ended once the vehicle has stood still for the
    patience (:class:`~offroad_sim.learn.mix.StopWatch`). Returns the runner's record."""
    from offroad_sim.learn.mix import STOP_PATIENCE_S, StopWatch, case_options

    case = job.get("case")
    watch = StopWatch(job.get("stop_patience_s", STOP_PATIENCE_S), env.unwrapped.control_dt)
    watch.reset(case["speed_mps"] if case else 0.0)
    return run_driver(env, driver, seed=job["seed"], options=case_options(case, job["seed"]) if case else None,
                      until=lambda v: watch.update(v.info["speed_mps"]), on_step=on_step)  # fmt: skip


def run_in_order(fn, jobs: list[dict[str, Any]], workers: int, desc: str, what: str) -> list[dict[str, Any]]:
    """``fn`` on every job in the worker pool; the results in job order.

    Raises:
        RuntimeError: a job failed (``what``, its scenario, seed and error are in the message).
    """
    results: dict[int, dict] = {}
    for i, res in run_jobs(fn, jobs, workers=workers, desc=desc):
        if "error" in res:
            raise RuntimeError(f"{what} {jobs[i]['scenario']} seed {jobs[i]['seed']}: {res['error']}")
        results[i] = res
    return [results[i] for i in range(len(jobs))]


def renumber_episodes(episodes: list[np.ndarray]) -> np.ndarray:
    """Episode indices of several parts, each numbered from 0, as one array numbered on across them."""
    offset, out = 0, []
    for e in episodes:
        out.append(e + offset)
        offset += int(e.max()) + 1
    return np.concatenate(out).astype(np.int32)


def demo_job(job: dict[str, Any]) -> dict[str, Any]:
    """One demonstration episode (runs in a pool worker): ``scenario``, ``seed``, ``perception``,
    ``spec`` (dict), ``learner`` (policy folder or None), ``beta``, ``camera_px``; optional ``rig``
    (default ``ideal``) and ``case`` (a :func:`~offroad_sim.learn.mix.random_case` on base
    ``scenario``: the episode drives its case world, starting at its speed)."""
    rig = job.get("rig", "ideal")
    env = worker_env(job["scenario"], job["camera_px"], rig)
    learner = worker_policy(job["learner"]) if job["learner"] is not None else None
    driver = ImitationDriver(ObservationSpec.from_dict(job["spec"]), job["perception"], learner, job["beta"],
                             seed=job["seed"], perception_config=job.get("perception_config"), rig=rig)  # fmt: skip
    rewards: list[float] = []
    rec = drive_entry(
        env, driver, job, on_step=lambda v: rewards.append(float(sum(v.info["reward_info"].values())))
    )
    obs = {k: np.stack([o[k] for o in driver.obs]) for k in driver.obs[0]}
    return {"obs": obs, "actions": np.stack(driver.actions), "returns": discounted(np.array(rewards)),
            "score": rec.score}  # fmt: skip


def collect(jobs: list[dict[str, Any]], workers: int, desc: str) -> tuple[Demonstrations, list[dict]]:
    """Runs demonstration jobs in the worker pool; returns the pairs and each episode's score.

    Raises:
        RuntimeError: a job failed (its error is in the message).
    """
    results = run_in_order(demo_job, jobs, workers, desc, "demonstration")
    parts = [Demonstrations(r["obs"], r["actions"], r["returns"], np.zeros(len(r["actions"]), np.int32))
             for r in results]  # fmt: skip
    return Demonstrations.concat(parts), [r["score"] for r in results]


def _tensors(obs: dict[str, np.ndarray], idx: np.ndarray) -> dict[str, torch.Tensor]:
    return {k: torch.as_tensor(v[idx]) for k, v in obs.items()}


def _predict(model, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor | None]:
    """(mean action, value or None) of an SB3 PPO or SAC policy, with gradients."""
    policy = model.policy
    if hasattr(policy, "mlp_extractor"):  # PPO's ActorCriticPolicy
        features = policy.extract_features(obs)
        if isinstance(features, tuple):
            latent_pi, latent_vf = (
                policy.mlp_extractor.forward_actor(features[0]),
                policy.mlp_extractor.forward_critic(features[1]),
            )
        else:
            latent_pi, latent_vf = policy.mlp_extractor(features)
        return policy.action_net(latent_pi), policy.value_net(latent_vf).squeeze(-1)
    return policy.actor(obs, deterministic=True), None  # SAC: the squashed mean action


def brake_weights(demos: Demonstrations, weight: float, horizon: int = BRAKE_HORIZON_STEPS) -> np.ndarray:
    """Per-pair cloning weights: ``weight`` where the expert brakes now or within the next ``horizon``
    steps of the same episode, 1 elsewhere.

    Braking is a few percent of the pairs, so a plain mean squared error lets the clone average it
    away and brake late or not at all; weighting the approach makes its onsets count.
    """
    brake = demos.actions[:, 1] < BRAKE_BELOW
    soon = brake.copy()
    for k in range(1, horizon + 1):
        later = np.zeros_like(brake)
        later[:-k] = brake[k:] & (demos.episode[k:] == demos.episode[:-k])
        soon |= later
    return np.where(soon, np.float32(weight), np.float32(1.0)).astype(np.float32)


class Cloner:
    """Minibatch steps of (weighted) behaviour cloning on ``demos``: the policy's mean action fitted
    to the expert's by MSE, weighted per pair by ``weights`` (e.g. :func:`brake_weights`), and for
    PPO its value to the returns (``value_coef``). With ``coast``, the targets are
    :func:`coast_light_brakes`. Its own Adam optimizer; ``log_std`` is left alone.
    """

    def __init__(self, model, demos: Demonstrations, *, lr: float = 3e-4, value_coef: float = 0.05,
                 weights: np.ndarray | None = None, coast: bool = False) -> None:  # fmt: skip
        self.model, self.demos, self.value_coef = model, demos, value_coef
        self.actions = torch.as_tensor(coast_light_brakes(demos.actions) if coast else demos.actions)
        self.returns = torch.as_tensor(demos.returns)
        self.weights = torch.as_tensor(np.ones(len(demos), np.float32) if weights is None else weights)
        self.params = [p for n, p in model.policy.named_parameters() if n != "log_std"]
        self.opt = torch.optim.Adam(self.params, lr=lr)

    def step(self, idx: np.ndarray) -> tuple[float, float]:
        """One gradient step on the pairs ``idx``; returns their (unweighted action MSE, value MSE)."""
        mean, value = _predict(self.model, _tensors(self.demos.obs, idx))
        sq = (mean - self.actions[idx]) ** 2
        fit = torch.mean(self.weights[idx, None] * sq) / torch.mean(self.weights[idx])
        v_loss = torch.mean((value - self.returns[idx]) ** 2) if value is not None else torch.zeros(())
        loss = fit + self.value_coef * v_loss if self.value_coef else fit
        self.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)
        self.opt.step()
        return float(torch.mean(sq).item()), float(v_loss.item())


def behaviour_clone(
    model, demos: Demonstrations, *, epochs: int = 10, batch_size: int = 256, lr: float = 3e-4,
    value_coef: float = 0.05, val_fraction: float = 0.1, seed: int = 0, progress: bool = True,
    weights: np.ndarray | None = None, coast: bool = False,
) -> list[dict[str, float]]:  # fmt: skip
    """Fits the policy's mean action to the expert's (MSE, weighted per pair by ``weights`` if given,
    e.g. :func:`brake_weights`; light brakes as coasting with ``coast``) and, for PPO, its value to
    the returns (:class:`Cloner`).

    Episodes are split into train and validation (``val_fraction``); returns per epoch
    ``{"epoch", "train_action_mse", "val_action_mse", "train_value_mse"}`` (the MSEs unweighted).
    """
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    episodes = np.unique(demos.episode)
    val_eps = (
        rng.choice(episodes, size=max(1, int(len(episodes) * val_fraction)), replace=False)
        if len(episodes) > 1
        else []
    )
    is_val = np.isin(demos.episode, val_eps)
    train_idx, val_idx = np.flatnonzero(~is_val), np.flatnonzero(is_val)
    cloner = Cloner(model, demos, lr=lr, value_coef=value_coef, weights=weights, coast=coast)
    history = []
    model.policy.set_training_mode(True)
    for epoch in tqdm(range(epochs), desc="behaviour cloning", unit="epoch", disable=not progress):
        order = rng.permutation(train_idx)
        a_sum = v_sum = 0.0
        for start in range(0, len(order), batch_size):
            idx = order[start : start + batch_size]
            a_loss, v_loss = cloner.step(idx)
            a_sum += a_loss * len(idx)
            v_sum += v_loss * len(idx)
        history.append({"epoch": epoch + 1, "train_action_mse": a_sum / max(len(train_idx), 1),
                        "val_action_mse": action_mse(model, demos, val_idx), "train_value_mse": v_sum / max(len(train_idx), 1)})  # fmt: skip
    model.policy.set_training_mode(False)
    return history


def action_mse(model, demos: Demonstrations, idx: np.ndarray, batch_size: int = 1024) -> float:
    """Mean squared error of the policy's mean action against the expert's on ``idx`` (nan if empty)."""
    if len(idx) == 0:
        return float("nan")
    total = 0.0
    with torch.no_grad():
        for start in range(0, len(idx), batch_size):
            part = idx[start : start + batch_size]
            mean, _ = _predict(model, _tensors(demos.obs, part))
            total += float(torch.sum((mean.clamp(-1, 1) - torch.as_tensor(demos.actions[part])) ** 2)) / 2
    return total / len(idx)
