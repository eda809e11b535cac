"""Steering DAgger on a finished policy (``offroad-sim train-steer``): the policy, with its brake head,
drives; the pilot on oracle labels labels each state it drives into with its **steering**; the policy
is cloned on the labels of all rounds so far and drives the next round.

Why: a policy fine-tuned by PPO drives faster than the pilot it was cloned from, and at its speed it
meets states the pilot's demonstrations never showed: the outside of a bend, a rock beside a narrow
trail straight ahead. There it does not steer away; its brake head stops it in front of the rock,
and a stopped vehicle whose straight corridor holds a rock stays stopped (trail_rough's time-limit
failures). DAgger (Ross et al. 2011) labels exactly those states with the expert's action.

Only the steering is the pilot's. The throttle label is the policy's own deterministic command in
the state (through its brake deadband, before its brake head; the command the driver computed): the speed it learned by RL is kept, not cloned back
to the pilot's, slower one. The value head is not fitted (``value_coef`` 0).

Every round starts from the base policy's weights and fits the aggregate of all rounds (the DAgger
rule: the data grows, the fit does not drift). Round ``k``'s policy folder is ``OUT/rounds/round_k``;
``OUT`` is the last round's, the base's ``policy.json`` (and brake head) with a ``steer_training``
section: what made it, and how each round's recordings drove (:func:`round_driving`).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write, write_json
from offroad_sim.learn.brake_training import check_rounds_and_seeds, round_driving
from offroad_sim.learn.imitation import (
    Demonstrations,
    behaviour_clone,
    drive_entry,
    expert_stack,
    run_in_order,
    worker_env,
    worker_policy,
)
from offroad_sim.rollout.pool import RunCost

STEER_STAGE = "steer_dagger"


class SteerRecorder:
    """Drives a :class:`~offroad_sim.learn.policy.PolicyDriver` (the learner, with its brake head) and
    records, every step, its policy observation and the label ``[expert steer, learner throttle]``:
    the oracle pilot's steering in the learner's state and the policy's own throttle command. The
    expert is stepped every step (its path filter and hazard memory follow the drive). A
    :class:`~offroad_sim.rollout.driver.Driver`."""

    def __init__(self, learner, rig: str) -> None:
        from offroad_sim.rollout import make_driver

        self.learner = learner
        self.expert = make_driver(expert_stack(rig))
        self.name = f"steer-recorder/{learner.name}"
        self.obs: list[dict[str, np.ndarray]] = []
        self.labels: list[np.ndarray] = []
        self.own_steer: list[float] = []

    def reset(self, env) -> None:
        self.learner.reset(env)
        self.expert.reset(env)
        self.obs, self.labels, self.own_steer = [], [], []

    def act(self, env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        action = self.learner.act(env, obs, info)
        pobs, own = self.learner.last_step.observation, self.learner.last_step.policy_action
        expert = np.asarray(self.expert.act(env, obs, info), np.float32)
        self.obs.append(pobs)
        self.labels.append(np.array([expert[0], own[1]], np.float32))
        self.own_steer.append(float(own[0]))
        return action

    def steer_gap(self) -> dict[str, float]:
        """How far the learner's steering was from the expert's over the episode: the mean absolute
        difference and the share of steps that differ by more than 0.2 (of the [-1, 1] command)."""
        gap = np.abs(np.array([lab[0] for lab in self.labels]) - np.array(self.own_steer))
        return {
            "mean": float(gap.mean()) if len(gap) else 0.0,
            "over_0_2": float((gap > 0.2).mean()) if len(gap) else 0.0,
        }


def steer_job(job: dict[str, Any]) -> dict[str, Any]:
    """One recorded episode in a pool worker: ``scenario``, ``seed``, ``case`` (or None), ``policy``
    (the folder that drives, with its head), ``perception``, ``rig``, ``camera_px``,
    ``stop_patience_s``; optional ``perception_config``. The policy is loaded once per worker
    (:func:`~offroad_sim.learn.imitation.worker_policy`): each round runs in a pool of its own, and
    the folder that drives a round is complete before the round starts."""
    from offroad_sim.learn.policy import PolicyDriver
    from offroad_sim.rollout.stack import Stack

    env = worker_env(job["scenario"], job["camera_px"], job["rig"])
    stack = Stack("steer-recorder", job["perception"], perception_config=job.get("perception_config"),
                  policy=job["policy"], rig=job["rig"], camera_px=job["camera_px"])  # fmt: skip
    learner = PolicyDriver(worker_policy(job["policy"]), job["perception"], config=stack.traversability(), memory=stack.memory(),
                           perception_config=job.get("perception_config"))  # fmt: skip
    driver = SteerRecorder(learner, job["rig"])
    rec = drive_entry(env, driver, job)
    obs = {k: np.stack([o[k] for o in driver.obs]) for k in driver.obs[0]}
    return {
        "obs": obs,
        "actions": np.stack(driver.labels),
        "score": {**rec.score, "steer_gap": driver.steer_gap()},
    }


@dataclass(frozen=True)
class SteerTrainConfig:
    """A ``train-steer`` run: see :func:`train_steer`. ``seeds`` is a half-open world-seed range."""

    out: Path
    policy: str
    perception: str = "default"
    perception_config: str | None = None
    rig: str = "zed2i"
    mix: str = "trail_rough=3,trail_easy=1,shadow_trail=1,rock_on_trail=1"
    seeds: tuple[int, int] = (23000, 24000)
    episodes: int = 60
    rounds: int = 3
    epochs: int = 4
    lr: float = 1e-4
    workers: int = 2
    camera_px: int = 128
    seed: int = 0
    stop_patience_s: float = 4.0
    command: str = ""
    progress: bool = True

    def __post_init__(self) -> None:
        check_rounds_and_seeds(self)
        if not 0.0 < self.lr <= 1e-2:
            raise InputError(f"--lr: expected a learning rate in (0, 0.01], got {self.lr!r}")


def _write_round(cfg: SteerTrainConfig, folder: Path, model, training: dict[str, Any]) -> Path:
    """``folder`` as a policy folder: ``model`` and the base's ``policy.json`` (its brake head and the
    head's weights too) with ``stage`` and ``steer_training``."""
    from offroad_sim.learn.policy import META_FILE, read_policy_meta, save_model
    from offroad_sim.resources import policy_dir, policy_record

    base = policy_dir(cfg.policy)
    meta = read_policy_meta(base)
    folder.mkdir(parents=True, exist_ok=True)
    head = meta.get("brake_head")
    if head is not None:
        atomic_write(folder / head["file"], lambda p: shutil.copyfile(base / head["file"], p))
    save_model(model, folder / "model.zip")
    write_json(
        folder / META_FILE,
        {**meta, "stage": STEER_STAGE, "base_policy": policy_record(cfg.policy), "steer_training": training},
    )
    return folder


def _earlier_cost(out: Path) -> tuple[float, float | None]:
    """Wall and CPU time [s] of the earlier (resumed) runs into ``out``, from its last round's record
    (CPU None where an earlier run kept none: one from before ``cpu_s`` was recorded)."""
    done = sorted((out / "rounds").glob("round_*/policy.json"))
    if not done:
        return 0.0, 0.0
    try:
        training = json.loads(done[-1].read_text())["steer_training"]
    except (OSError, ValueError, KeyError):
        return 0.0, None
    cpu = training.get("cpu_s")
    return float(training.get("wall_s", 0.0)), None if cpu is None else float(cpu)


def plot_steer_rounds(out: Path, rounds: list[dict[str, Any]]) -> Path:
    """``rounds.png``: per round, how its recordings drove (trail goals, trail episodes stalled, hazard
    episodes with a collision) and how far the driving policy steered from the pilot (mean absolute gap)."""
    import matplotlib.pyplot as plt

    from offroad_sim.io import save_figure

    k = [r["round"] for r in rounds]
    d = [r["driving"] for r in rounds]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].plot(k, [x["trail_goals"] / max(x["trail_episodes"], 1) for x in d], "o-", label="trail goals")
    axes[0].plot(k, [x["trail_stalls"] / max(x["trail_episodes"], 1) for x in d], "o-",
                 label="trail episodes stalled (stopped for the patience)")  # fmt: skip
    axes[0].plot(k, [x["hazard_collisions"] / max(x["hazard_episodes"], 1) for x in d], "o-",
                 label="hazard episodes with a collision")  # fmt: skip
    axes[0].set(title="recorded driving (round 0: the base policy)", xlabel="round (driven by round k - 1)",
                ylim=(-0.05, 1.05))  # fmt: skip
    axes[0].legend(fontsize=8)
    axes[1].plot(k, [x["steer_gap"] if x.get("steer_gap") is not None else np.nan for x in d], "o-")
    axes[1].set(title="|pilot steer - policy steer|, mean per step", xlabel="round")
    for ax in axes:
        ax.set_xticks(k)
    fig.tight_layout()
    return save_figure(Path(out) / "rounds.png", fig)


def train_steer(cfg: SteerTrainConfig) -> dict[str, Any]:
    """``cfg.rounds`` rounds of ``cfg.episodes`` episodes drawn from the mix: round 0 driven by the
    base policy, round k by round k - 1's; after each, the base's weights cloned on all rounds'
    labels (:class:`SteerRecorder`) for ``cfg.epochs`` epochs. Resumed, a round whose recordings are
    in ``OUT/demos`` is not driven again, one whose folder ``OUT/rounds/round_K`` is written is not
    fit again."""
    from offroad_sim.learn.mix import ScenarioMix
    from offroad_sim.learn.policy import META_FILE, MODEL_FILE, algorithm_class, read_policy_meta
    from offroad_sim.learn.train import demo_entries
    from offroad_sim.resources import policy_dir

    base = policy_dir(cfg.policy)
    meta = read_policy_meta(base)
    if meta["algorithm"] not in ("ppo", "sac"):  # the cloning fits a feed-forward policy
        raise InputError(f"--policy: {base} is {meta['algorithm']}; train-steer clones ppo or sac policies")
    mix = ScenarioMix.parse(cfg.mix)
    out = Path(cfg.out)
    cost = RunCost(*_earlier_cost(out))
    parts, rounds = [], []
    for k in range(cfg.rounds):
        driver_folder = str(base) if k == 0 else str(out / "rounds" / f"round_{k - 1}")
        jobs = [{**entry, "policy": driver_folder, "perception": cfg.perception,
                 "perception_config": cfg.perception_config, "rig": cfg.rig,
                 "camera_px": cfg.camera_px, "stop_patience_s": cfg.stop_patience_s}
                for entry in demo_entries(mix, cfg.seeds, cfg.episodes, cfg.seed + k)]  # fmt: skip
        path = out / "demos" / f"round_{k}.npz"
        if not path.exists():
            results = run_in_order(steer_job, jobs, cfg.workers, f"steer labels round {k}", "steer recording")
            part = Demonstrations.concat([
                Demonstrations(r["obs"], r["actions"], np.zeros(len(r["actions"]), np.float32),
                               np.zeros(len(r["actions"]), np.int32)) for r in results
            ])  # fmt: skip
            path.parent.mkdir(parents=True, exist_ok=True)
            part.save(path)
            write_json(path.with_suffix(".scores.json"), [r["score"] for r in results])
        parts.append(Demonstrations.load(path))
        scores = json.loads(path.with_suffix(".scores.json").read_text())
        driving = round_driving(jobs, scores)
        driving["trail_stalls"] = sum(  # a trail episode ended by the stop patience: stopped for good
            1 for j, s in zip(jobs, scores, strict=True)
            if j["case"] is None and j["scenario"] != "rock_on_trail" and s["termination"] == "until"
        )  # fmt: skip
        gaps = [s["steer_gap"]["mean"] for s in scores if "steer_gap" in s]
        driving["steer_gap"] = float(np.mean(gaps)) if gaps else None
        folder = out / "rounds" / f"round_{k}"
        if (folder / MODEL_FILE).exists():
            rounds.append({**json.loads((folder / "round.json").read_text()), "driving": driving})
            continue
        data = Demonstrations.concat(parts)
        model = algorithm_class(meta["algorithm"]).load(str(base / MODEL_FILE), device="cpu")
        history = behaviour_clone(model, data, epochs=cfg.epochs, lr=cfg.lr, value_coef=0.0, seed=cfg.seed + k,
                                  progress=cfg.progress)  # fmt: skip
        rounds.append({"round": k, "pairs": len(data), "driven_by": driver_folder, "history": history,
                       "driving": driving})  # fmt: skip
        training = {"mix": mix.to_dict(), "seeds": f"{cfg.seeds[0]}:{cfg.seeds[1]}", "episodes_per_round": cfg.episodes,
                    "epochs": cfg.epochs, "lr": cfg.lr, "perception": cfg.perception,
                    "perception_config": cfg.perception_config, "rig": cfg.rig,
                    "rounds": rounds, **cost.totals(), "command": cfg.command}  # fmt: skip
        _write_round(cfg, folder, model, training)
        write_json(folder / "round.json", rounds[-1])
    last = out / "rounds" / f"round_{cfg.rounds - 1}"
    for name in [p.name for p in last.iterdir() if p.is_file() and p.name not in ("round.json", META_FILE)]:
        atomic_write(out / name, lambda p, n=name: shutil.copyfile(last / n, p))
    final = json.loads((last / META_FILE).read_text())
    final["steer_training"]["rounds"] = rounds  # every round's driving, also after a resume that fit nothing
    write_json(out / META_FILE, final)
    plot_steer_rounds(out, rounds)
    return {"out": str(out), "rounds": rounds}
