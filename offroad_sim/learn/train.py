"""``offroad-sim train-policy``: behaviour cloning from the pilot (with DAgger rounds), then PPO or SAC
on segmentation observations, with checkpoints, resume, TensorBoard and held-out evaluations.

Layout of ``OUT``::

    demos/round_K.npz        demonstrations of each imitation round (kept: a resume skips them)
    bc/                      the policy after behaviour cloning (a drivable policy folder)
    checkpoints/latest.zip   the RL model, written atomically every --checkpoint-every steps
    best/                    the policy with the best held-out evaluation so far
    model.zip, policy.json   the final policy (a policy folder)
    evals.jsonl              every held-out evaluation (goal rate, phantom brakes per km, collisions)
    train_state.json         progress, wall and CPU time, the command
    monitor*.csv, tb/        VecMonitor episodes (monitor.csv, then monitor_K.monitor.csv per resumed
                             segment) and TensorBoard logs
    curves.png               training curves

Every reset of every RL worker and every demonstration draws its scenario (or a braking-style case
world) and world seed from the run's weighted mix (``--mix``, :mod:`offroad_sim.learn.mix`); DAgger
rounds weigh its hazard entries ``--dagger-hazard-weight`` times more. ``--reward shaped`` trains on
the stop-shaped reward (:mod:`offroad_sim.learn.reward`); evaluations score the env's scorer. The
training envs, the demonstrations and the held-out evaluations sense through ``--rig`` (exact
sensing by default).

RL workers are SubprocVecEnv (spawn) processes. By default each worker segments its own frames
(:class:`~offroad_sim.envs.segmentation_obs.SegmentationObservation`, ONNX Runtime, one thread);
``--segmentation batched`` renders in the workers and segments all frames of a step in the main
process (:class:`~offroad_sim.envs.segmentation_obs.VecSegmentation`). On 2 cores the per-worker way
is faster: ``offroad-sim bench`` measures both (``docs/performance.md``).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from offroad_sim.envs.segmentation_obs import ObservationSpec
from offroad_sim.errors import InputError
from offroad_sim.io import save_figure, write_json
from offroad_sim.learn.features import policy_kwargs
from offroad_sim.learn.imitation import Cloner, Demonstrations, behaviour_clone, brake_weights, collect
from offroad_sim.learn.mix import STOP_PATIENCE_S, ScenarioMix, draw_episode
from offroad_sim.learn.policy import (
    ALGORITHMS,
    MODEL_FILE,
    POLICY_FORMAT,
    RECURRENT,
    BrakeDeadband,
    algorithm_class,
    check_brake_deadband,
    save_model,
    save_policy,
)
from offroad_sim.perception.runtime.resolve import TRUTH_KINDS, perception_kind
from offroad_sim.rollout import Stack, run_episode, run_jobs, summarize
from offroad_sim.rollout.pool import WORKER_ENV, cpu_seconds

PPO_CONFIG = {"n_steps": 512, "batch_size": 256, "n_epochs": 4, "learning_rate": 1e-4, "gamma": 0.99,
              "gae_lambda": 0.95, "clip_range": 0.1, "ent_coef": 0.0, "max_grad_norm": 0.5}  # fmt: skip
SAC_CONFIG = {"buffer_size": 50_000, "batch_size": 256, "learning_rate": 3e-4, "learning_starts": 1_000,
              "train_freq": 4, "gradient_steps": 1}  # fmt: skip
# torch threads of the learner during RL: the env workers have the cores, and more threads spin against
# them (2 cores, 2 workers, another job running: 7 env steps/s with torch's default 2 against 30-70
# with 1, 2026-12-24)
LEARNER_THREADS = 1
LOG_STD_INIT = -1.2  # PPO's initial action noise: std 0.3 of the [-1, 1] range


@dataclass
class TrainConfig:
    """A training run (the CLI's flags)."""

    out: Path
    algo: str = "ppo"
    perception: str = "default"
    perception_config: str | None = None
    mix: ScenarioMix | str = "trail_easy,trail_rough"
    seeds: tuple[int, int] = (1000, 1100)
    eval_seeds: tuple[int, int] = (1100, 1103)
    timesteps: int = 100_000
    n_envs: int = 2
    bc_episodes: int = 0
    dagger_rounds: int = 0
    bc_epochs: int = 10
    eval_every: int = 20_000
    checkpoint_every: int = 10_000
    seed: int = 0
    spec: ObservationSpec = field(default_factory=ObservationSpec)
    workers: int = 2
    camera_px: int = 128
    batched_segmentation: bool = False  # segment in the main process (one batch) instead of in each worker
    resume: bool = False
    progress: bool = True
    command: str = ""
    reward: str = "env"  # or "shaped" (offroad_sim.learn.reward)
    shaping: dict[str, float] = field(default_factory=dict)  # StopShaping overrides
    rig: str = "ideal"
    stop_patience_s: float = STOP_PATIENCE_S
    dagger_hazard_weight: float = 1.0
    # cloning weight of the pairs within BRAKE_HORIZON_STEPS before an expert brake
    bc_brake_weight: float = 1.0
    bc_anchor_batches: int = 0  # PPO: cloning minibatches on the demonstrations after each PPO update
    bc_coast: bool = False  # clone the pilot's light brakes as coasting (imitation.coast_light_brakes)
    brake_deadband: float = 0.0  # policy.apply_brake_deadband, in training and in the policy folder
    eval_max_steps: int = 300  # step cap of a held-out rock_on_trail episode (it stops for the rock)
    critic_warmup_steps: int = 0  # PPO: RL steps with the actor frozen, the value head learning alone

    def __post_init__(self) -> None:
        from offroad_sim.learn.reward import REWARDS

        self.mix = ScenarioMix.parse(self.mix)
        if self.reward not in REWARDS:
            raise InputError(f"--reward: {self.reward!r} is not allowed; allowed: {', '.join(REWARDS)}")
        for name in ("dagger_hazard_weight", "bc_brake_weight"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"--{name.replace('_', '-')}: expected a number > 0, got {v!r}")
        if self.algo not in ALGORITHMS:
            raise InputError(f"--algo: {self.algo!r} is not allowed; allowed: {', '.join(ALGORITHMS)}")
        if self.algo in RECURRENT and (self.bc_episodes or self.critic_warmup_steps):
            raise InputError(f"--algo {self.algo}: trains by RL alone (--bc-episodes 0, --critic-warmup-steps 0): "
                             "behaviour cloning here fits single steps, not a recurrent state")  # fmt: skip
        a, b = self.seeds
        c, d = self.eval_seeds
        if max(a, c) < min(b, d):
            raise InputError(f"--eval-seeds {c}:{d} overlap the training --seeds {a}:{b}")
        for name in ("timesteps", "bc_episodes", "dagger_rounds", "bc_epochs", "bc_anchor_batches"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InputError(f"--{name.replace('_', '-')}: expected a whole number >= 0, got {v!r}")
        if self.bc_anchor_batches and not self.bc_episodes:
            raise InputError("--bc-anchor-batches: needs --bc-episodes > 0 (it clones the demonstrations)")
        if self.dagger_rounds and not self.bc_episodes:
            raise InputError("--dagger-rounds: needs --bc-episodes > 0 (DAgger starts from a cloned policy)")
        check_brake_deadband(self.brake_deadband, "--brake-deadband")
        if self.n_envs < 1:
            raise InputError(f"--n-envs: expected a whole number >= 1, got {self.n_envs!r}")


@contextlib.contextmanager
def learner_threads(n: int = LEARNER_THREADS):
    """torch's intra-op threads in this process (the learner) set to ``n`` while RL runs."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def make_vec_env(cfg: TrainConfig, batched: bool = True):
    """SubprocVecEnv (spawn) of ``dict`` envs, each drawing from the run's mix at every reset
    (:class:`~offroad_sim.learn.mix.ScenarioMixEnv`) on the training seeds, with the run's reward,
    monitored. ``batched``: the frames of a step are segmented together in the main process
    (:class:`VecSegmentation`); else each worker segments its own (:class:`SegmentationObservation`).
    The workers render no colour where the perception reads the ground truth and the policy sees
    no depth."""
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from offroad_sim.envs.segmentation_obs import SegmentationObservation, VecSegmentation
    from offroad_sim.learn.mix import ScenarioMixEnv
    from offroad_sim.learn.reward import shaped

    # a segmentation from the ground truth (oracle, error model) needs no colour unless the policy
    # sees depth (the rig's texture test reads the colour)
    colour = perception_kind(cfg.perception) not in TRUTH_KINDS or cfg.spec.depth

    def make():
        os.environ.update(WORKER_ENV)
        torch.set_num_threads(1)
        env = ScenarioMixEnv(cfg.mix, cfg.seeds, cfg.stop_patience_s, camera_width=cfg.camera_px,
                             camera_height=cfg.camera_px, cached_worlds=8, rig=cfg.rig, render_rgb=colour)  # fmt: skip
        env = shaped(env, cfg.reward, cfg.shaping)
        if cfg.brake_deadband:
            env = BrakeDeadband(env, cfg.brake_deadband)
        return (
            env if batched else SegmentationObservation(env, cfg.perception, cfg.spec, cfg.perception_config)
        )

    venv = SubprocVecEnv([make] * cfg.n_envs, start_method="spawn")
    venv.seed(cfg.seed)
    segment = len(list(cfg.out.glob("monitor*.csv")))  # a resumed run starts a file of its own
    venv = VecMonitor(
        venv, filename=str(cfg.out / ("monitor.csv" if segment == 0 else f"monitor_{segment}.monitor.csv"))
    )
    return VecSegmentation(venv, cfg.perception, cfg.spec, cfg.perception_config) if batched else venv


def hyperparameters(algo: str) -> dict[str, Any]:
    """The run's SB3 hyperparameters: RecurrentPPO takes PPO's (its LSTM at sb3-contrib's defaults,
    one 256-unit layer for the actor and one for the critic)."""
    return dict(SAC_CONFIG) if algo == "sac" else dict(PPO_CONFIG)


def new_model(cfg: TrainConfig, venv):
    cls = algorithm_class(cfg.algo)
    extra = {} if cfg.algo == "sac" else {"log_std_init": LOG_STD_INIT}
    policy = "MultiInputLstmPolicy" if cfg.algo in RECURRENT else "MultiInputPolicy"
    return cls(policy, venv, policy_kwargs=policy_kwargs(**extra), seed=cfg.seed, verbose=0,
               device="cpu", tensorboard_log=str(cfg.out / "tb"), **hyperparameters(cfg.algo))  # fmt: skip


def policy_meta(cfg: TrainConfig, state: dict[str, Any], stage: str, metrics: dict | None = None) -> dict:
    """The ``policy.json`` of a policy folder written by this run."""
    return {
        "format": POLICY_FORMAT,
        "algorithm": cfg.algo,
        "stage": stage,
        "observation": cfg.spec.to_dict(),
        "perception": cfg.perception,
        **({"perception_config": cfg.perception_config} if cfg.perception_config else {}),
        "scenarios": list(cfg.mix.scenarios),
        "mix": cfg.mix.to_dict(),
        "reward": cfg.reward,
        **({"shaping": _shaping(cfg)} if cfg.reward == "shaped" else {}),
        "rig": cfg.rig,
        "train_seeds": f"{cfg.seeds[0]}:{cfg.seeds[1]}",
        "eval_seeds": f"{cfg.eval_seeds[0]}:{cfg.eval_seeds[1]}",
        "hyperparameters": hyperparameters(cfg.algo),
        "bc_brake_weight": cfg.bc_brake_weight,
        "bc_anchor_batches": cfg.bc_anchor_batches,
        "bc_coast": cfg.bc_coast,
        **({"action": {"brake_deadband": cfg.brake_deadband}} if cfg.brake_deadband else {}),
        "training": {k: state.get(k) for k in ("env_steps", "demo_steps", "wall_s", "cpu_s", "bc")},
        "metrics": metrics or {},
        "command": cfg.command,
    }


def _shaping(cfg: TrainConfig) -> dict[str, float]:
    from offroad_sim.learn.reward import StopShaping

    return StopShaping(**cfg.shaping).to_dict()


def _eval_job(job: dict[str, Any]) -> dict[str, Any]:
    """One held-out episode (runs in a pool worker): ``stack`` (with the policy folder), ``scenario``,
    ``seed``, ``max_steps``; returns the score."""
    rec = run_episode(job["scenario"], job["seed"], job["stack"], max_steps=job["max_steps"], progress=False)
    return rec.score


def evaluate(model, cfg: TrainConfig, progress: bool = False) -> dict[str, Any]:
    """Held-out evaluation in ``cfg.workers`` pool workers: the model (saved to ``OUT/eval_policy``)
    drives every named scenario of the mix on the eval seeds (``rock_on_trail`` for at most
    ``eval_max_steps``); the summary of :func:`~offroad_sim.rollout.runner.summarize` on the trails
    plus ``goal_rate``, ``mean_speed_mps``, ``hazard_episodes`` and ``hazard_collisions`` (on
    ``rock_on_trail``)."""
    folder = save_policy(cfg.out / "eval_policy", model, policy_meta(cfg, {}, "eval"))
    stack = Stack(
        "policy_in_training",
        perception=cfg.perception,
        camera_px=cfg.camera_px,
        perception_config=cfg.perception_config,
        policy=str(folder),
        rig=cfg.rig,  # as the training envs sense
    )
    jobs = [{"stack": stack, "scenario": s, "seed": seed,
             "max_steps": cfg.eval_max_steps if s == "rock_on_trail" else None}
            for s in cfg.mix.scenarios for seed in range(*cfg.eval_seeds)]  # fmt: skip
    results: dict[int, dict] = {}
    for i, res in run_jobs(_eval_job, jobs, workers=cfg.workers, progress=progress, desc="held-out eval"):
        if "error" in res:
            raise RuntimeError(f"held-out {jobs[i]['scenario']} seed {jobs[i]['seed']}: {res['error']}")
        results[i] = res
    scores = [results[i] for i in range(len(jobs))]
    hazard = [j["scenario"] == "rock_on_trail" for j in jobs]
    trail = [sc for sc, h in zip(scores, hazard, strict=True) if not h]
    hazard_collisions = sum(int(sc["collisions"]) for sc, h in zip(scores, hazard, strict=True) if h)
    summary = summarize(trail or scores)  # goals, speed and phantom brakes on the trails
    summary["goal_rate"] = summary["successes"] / max(summary["episodes"], 1)
    summary["mean_speed_mps"] = float(np.mean([s["mean_speed_mps"] for s in (trail or scores)]))
    summary["hazard_episodes"] = len(scores) - len(trail)
    summary["hazard_collisions"] = hazard_collisions
    return summary


def _rank(metrics: dict[str, Any]) -> tuple:
    """Better is: fewer collisions with hazards, more goals, fewer collisions, fewer phantom brakes
    per km, more completion."""
    return (-metrics.get("hazard_collisions", 0), metrics["successes"], -metrics["collisions"],
            -metrics["phantom_brakes_per_km"], metrics["mean_route_completion"])  # fmt: skip


class _State:
    """``train_state.json``: survives a resume."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
        self.data.setdefault("wall_s", 0.0)
        self.data.setdefault("cpu_s", 0.0)
        self.data.setdefault("env_steps", 0)
        self.data.setdefault("demo_steps", 0)
        self._t0, self._c0 = time.perf_counter(), cpu_seconds()

    def save(self, **updates: Any) -> None:
        now, cpu = time.perf_counter(), cpu_seconds()
        self.data["wall_s"] += now - self._t0
        self.data["cpu_s"] += cpu - self._c0
        self._t0, self._c0 = now, cpu
        self.data.update(updates)
        write_json(self.path, self.data)


def cloning_targets(cfg: TrainConfig, demos: Demonstrations) -> dict[str, Any]:
    """The run's cloning ``weights`` (``--bc-brake-weight``) and ``coast`` (``--bc-coast``) for
    :class:`~offroad_sim.learn.imitation.Cloner`, the same in cloning and in the anchor."""
    weights = brake_weights(demos, cfg.bc_brake_weight) if cfg.bc_brake_weight != 1 else None
    return {"weights": weights, "coast": cfg.bc_coast}


def _imitation(cfg: TrainConfig, model, state: _State) -> None:
    """Demonstrations by the oracle pilot, behaviour cloning, DAgger rounds; writes ``OUT/bc``."""
    rounds = []
    for k in range(cfg.dagger_rounds + 1):
        path = cfg.out / "demos" / f"round_{k}.npz"
        beta = 1.0 if k == 0 else 0.5**k  # the learner drives more each round
        mix = cfg.mix if k == 0 else cfg.mix.hazard_weighted(cfg.dagger_hazard_weight)
        if not path.exists():
            jobs = [{**entry, "perception": cfg.perception, "perception_config": cfg.perception_config,
                     "spec": cfg.spec.to_dict(), "learner": None if k == 0 else str(cfg.out / "bc"), "beta": beta,
                     "camera_px": cfg.camera_px, "rig": cfg.rig, "stop_patience_s": cfg.stop_patience_s}
                    for entry in demo_entries(mix, cfg.seeds, cfg.bc_episodes, cfg.seed + k)]  # fmt: skip
            demos, scores = collect(jobs, cfg.workers, f"demonstrations round {k} (beta {beta:g})")
            path.parent.mkdir(parents=True, exist_ok=True)
            demos.save(path)
            state.data["demo_steps"] += len(demos)
        rounds.append(Demonstrations.load(path))
        data = Demonstrations.concat(rounds)
        history = behaviour_clone(model, data, epochs=cfg.bc_epochs, seed=cfg.seed + k, progress=cfg.progress,
                                  **cloning_targets(cfg, data))  # fmt: skip
        last = k == cfg.dagger_rounds  # only the final cloned policy is evaluated (it is what RL starts from)
        metrics = evaluate(model, cfg, progress=cfg.progress) if last else None
        bc = {"rounds": k + 1, "pairs": len(data), "history": history, **({"eval": metrics} if last else {})}
        state.save(bc=bc)
        save_policy(cfg.out / "bc", model, policy_meta(cfg, state.data, f"bc_round_{k}", metrics))
        tqdm.write(f"imitation round {k}: {len(data)} pairs, val action MSE {history[-1]['val_action_mse']:.4f}"
                   + (f", held-out goals {metrics['successes']}/{metrics['episodes']}, collisions {metrics['collisions']} "
                      f"(hazard worlds {metrics['hazard_collisions']}/{metrics['hazard_episodes']}), "
                      f"phantom/km {metrics['phantom_brakes_per_km']:.2f}" if last else ""))  # fmt: skip
    state.save(bc_done=True)


def demo_entries(mix: ScenarioMix, seeds: tuple[int, int], n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` demonstration episodes drawn from ``mix``: ``{"scenario", "seed", "case"}`` (``case``
    a :func:`~offroad_sim.learn.mix.random_case` for the ``cases`` entry, else None)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        name, world_seed, case = draw_episode(mix, rng, seeds)
        out.append({"scenario": case["base"] if case else name, "seed": world_seed, "case": case})
    return out


class CloningAnchor:
    """Keeps PPO near the demonstrations: ``batches`` minibatches of (brake-weighted) behaviour
    cloning on every demonstration round of the run after each PPO update (the actor only; the value
    head keeps learning the RL returns). Without it PPO unlearned the cloned stops in every run."""

    def __init__(self, cfg: TrainConfig, model) -> None:
        rounds = sorted((cfg.out / "demos").glob("round_*.npz"))
        if not rounds:
            raise InputError(f"--bc-anchor-batches: {cfg.out / 'demos'} holds no demonstrations")
        demos = Demonstrations.concat([Demonstrations.load(p) for p in rounds])
        self.cloner = Cloner(model, demos, lr=PPO_CONFIG["learning_rate"], value_coef=0.0,
                             **cloning_targets(cfg, demos))  # fmt: skip
        self.batches, self.size = cfg.bc_anchor_batches, PPO_CONFIG["batch_size"]
        self.rng = np.random.default_rng(cfg.seed + 7919)

    def step(self) -> float:
        """Runs the minibatches; returns their mean (unweighted) action MSE."""
        n = len(self.cloner.demos)
        losses = [self.cloner.step(self.rng.integers(0, n, self.size))[0] for _ in range(self.batches)]
        return float(np.mean(losses))


def _callback(cfg: TrainConfig, state: _State, total: int, anchor: CloningAnchor | None = None):
    from stable_baselines3.common.callbacks import BaseCallback

    class Periodic(BaseCallback):
        """Progress bar, atomic checkpoints, held-out evaluations (logged to TensorBoard) and the
        cloning anchor after each PPO update."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=self.num_timesteps, desc=f"{cfg.algo} training", unit="step",
                            disable=not cfg.progress, mininterval=1.0)  # fmt: skip
            self.last_ckpt = self.last_eval = self.num_timesteps
            self.updated = False  # a rollout starts after each PPO update but the first

        def _on_rollout_start(self) -> None:
            if anchor is not None and self.updated:
                self.logger.record("train/anchor_action_mse", anchor.step())
            self.updated = True

        def _on_step(self) -> bool:
            self.bar.update(self.model.n_envs)
            if self.num_timesteps - self.last_ckpt >= cfg.checkpoint_every:
                self._checkpoint()
            if cfg.eval_every and self.num_timesteps - self.last_eval >= cfg.eval_every:
                self._evaluate()
            return True

        def _checkpoint(self) -> None:
            self.last_ckpt = self.num_timesteps
            save_model(self.model, cfg.out / "checkpoints" / "latest.zip")
            state.save(env_steps=int(self.num_timesteps))

        def _evaluate(self) -> None:
            self.last_eval = self.num_timesteps
            metrics = evaluate(self.model, cfg)
            for key in (
                "hazard_collisions",
                "goal_rate",
                "phantom_brakes_per_km",
                "collisions",
                "mean_route_completion",
                "mean_speed_mps",
            ):
                self.logger.record(f"eval/{key}", metrics[key])
            record = {"env_steps": int(self.num_timesteps), **metrics}
            with (cfg.out / "evals.jsonl").open("a") as fh:
                fh.write(json.dumps(record) + "\n")
            best = state.data.get("best")
            if best is None or _rank(metrics) > _rank(best):
                state.save(best=record)
                save_policy(cfg.out / "best", self.model, policy_meta(cfg, state.data, "best", metrics))
            tqdm.write(f"eval at {self.num_timesteps}: goals {metrics['successes']}/{metrics['episodes']}, "
                       f"collisions {metrics['collisions']} (hazard worlds {metrics['hazard_collisions']}/{metrics['hazard_episodes']}), phantom/km {metrics['phantom_brakes_per_km']:.2f}")  # fmt: skip

        def _on_training_end(self) -> None:
            self.bar.close()
            self._checkpoint()

    return Periodic()


@contextlib.contextmanager
def frozen_actor(model):
    """PPO with only the value function learning: the features extractor, the actor's layers and
    the action noise get no gradient (Adam skips them), so the cloned behaviour is kept while the
    critic, fitted to the demonstrations' env returns, learns the returns of the training reward.
    Without it the first updates, driven by a critic that does not know the shaped reward, undid
    the clone's stops for rocks within 30,000 steps."""
    policy = model.policy
    actor = [
        p for n, p in policy.named_parameters() if not n.startswith(("value_net", "mlp_extractor.value_net"))
    ]
    for p in actor:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in actor:
            p.requires_grad_(True)


def train_policy(cfg: TrainConfig) -> dict[str, Any]:
    """Runs (or resumes) a training run; returns the final ``policy.json``."""
    from offroad_sim.learn.policy import check_spaces

    cfg.out.mkdir(parents=True, exist_ok=True)
    state = _State(cfg.out / "train_state.json")
    if state.data.get("config") and not cfg.resume:
        raise InputError(
            f"--out: {cfg.out} holds a training run; pass --resume to go on or pick a new folder"
        )
    state.save(config={"algo": cfg.algo, "perception": cfg.perception,
                       **({"perception_config": cfg.perception_config} if cfg.perception_config else {}), "mix": cfg.mix.to_dict(),
                       "reward": cfg.reward, "rig": cfg.rig,
                       "seeds": list(cfg.seeds), "eval_seeds": list(cfg.eval_seeds), "spec": cfg.spec.to_dict(),
                       "bc_brake_weight": cfg.bc_brake_weight, "bc_anchor_batches": cfg.bc_anchor_batches,
                       "bc_coast": cfg.bc_coast, "brake_deadband": cfg.brake_deadband, "seed": cfg.seed}, command=cfg.command)  # fmt: skip
    torch.manual_seed(cfg.seed)
    venv = make_vec_env(cfg, batched=cfg.batched_segmentation)
    try:
        latest = cfg.out / "checkpoints" / "latest.zip"
        if cfg.resume and latest.exists():
            model = algorithm_class(cfg.algo).load(latest, env=venv, device="cpu",
                                                   tensorboard_log=str(cfg.out / "tb"))  # fmt: skip
            check_spaces(model.observation_space, cfg.spec.space(), latest)
        else:
            model = new_model(cfg, venv)
            if cfg.bc_episodes and not state.data.get("bc_done"):
                _imitation(cfg, model, state)
            elif cfg.bc_episodes:  # resumed after imitation, before the first RL checkpoint
                model.set_parameters(str(cfg.out / "bc" / MODEL_FILE), device="cpu")
        warmup = min(cfg.critic_warmup_steps, cfg.timesteps) - int(model.num_timesteps)
        with learner_threads():
            if warmup > 0 and cfg.algo == "ppo":  # the value head learns the (shaped) returns first
                with frozen_actor(model):
                    model.learn(warmup, callback=_callback(cfg, state, cfg.timesteps), reset_num_timesteps=False,
                                tb_log_name=cfg.algo)  # fmt: skip
            remaining = max(0, cfg.timesteps - int(model.num_timesteps))
            if remaining:
                anchor = CloningAnchor(cfg, model) if cfg.bc_anchor_batches and cfg.algo == "ppo" else None
                model.learn(remaining, callback=_callback(cfg, state, cfg.timesteps, anchor),
                            reset_num_timesteps=False, tb_log_name=cfg.algo)  # fmt: skip
        state.save(env_steps=int(model.num_timesteps))
    finally:
        venv.close()
    state.save()  # the closed workers' CPU time is in RUSAGE_CHILDREN now
    metrics = evaluate(model, cfg, progress=cfg.progress)
    state.save(final=metrics)
    meta = policy_meta(cfg, state.data, "final", metrics)
    save_policy(cfg.out, model, meta)
    plot_curves(cfg.out)
    return meta


def _tb_scalars(tb_dir: Path, tag: str) -> list[tuple[int, float]]:
    """(step, value) of a TensorBoard scalar over every run folder under ``tb_dir``, by step."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    points: dict[int, float] = {}
    for run in sorted(p for p in tb_dir.glob("*") if p.is_dir()):
        acc = EventAccumulator(str(run))
        acc.Reload()
        if tag in acc.Tags().get("scalars", []):
            points.update({e.step: e.value for e in acc.Scalars(tag)})
    return sorted(points.items())


def plot_curves(out: Path) -> Path:
    """``curves.png``: the RL episode return (TensorBoard's ``rollout/ep_rew_mean``) and every
    held-out evaluation, behaviour cloning alone drawn at 0 RL steps."""
    import matplotlib.pyplot as plt

    state = json.loads((out / "train_state.json").read_text()) if (out / "train_state.json").exists() else {}
    evals = (
        [json.loads(ln) for ln in (out / "evals.jsonl").read_text().splitlines()]
        if (out / "evals.jsonl").exists()
        else []
    )
    bc = (state.get("bc") or {}).get("eval")
    points = ([{"env_steps": 0, **bc}] if bc else []) + evals
    if state.get("final"):
        points.append({"env_steps": state.get("env_steps", 0), **state["final"]})
    points = sorted({p["env_steps"]: p for p in points}.values(), key=lambda p: p["env_steps"])
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    returns = _tb_scalars(out / "tb", "rollout/ep_rew_mean") if (out / "tb").is_dir() else []
    if returns:
        axes[0].plot(*zip(*returns, strict=True))
    axes[0].set(title="RL: mean episode return (last 100)", xlabel="RL env steps")
    x = [p["env_steps"] for p in points]
    for ax, keys, title in (
        (axes[1], ("goal_rate", "mean_route_completion"), "held-out goals"),
        (axes[2], ("phantom_brakes_per_km", "collisions"), "held-out braking"),
        (axes[3], ("mean_speed_mps",), "held-out mean speed [m/s]"),
    ):
        for key in keys:
            ax.plot(x, [p[key] for p in points], "o-", label=key.replace("_", " "))
        ax.set(title=title, xlabel="RL env steps (0: behaviour cloning alone)")
        ax.legend(fontsize=8)
    axes[1].set_ylim(-0.05, 1.05)
    fig.tight_layout()
    return save_figure(out / "curves.png", fig)
