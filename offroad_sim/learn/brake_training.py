"""Training the learned brake head (:mod:`offroad_sim.learn.brake_head`): recording its inputs and
labels while a base policy drives a scenario mix, fitting it, and ``offroad-sim train-brake``.

Round 0 records with a teacher that brakes on the ground truth (so the data hold the stops a working
head makes), later rounds with the head of the previous round braking (DAgger: the states the head's
own errors lead to). The label of a frame is whether the ground-truth corridor (the scorer's stopping
corridor, or with ``label_margin_m`` one that much wider than the vehicle) holds a hazard at the
step a command computed from it acts (:func:`brake_labels`). With ``label_latch`` a brake once
justified stays the target while that hazard stays ahead and the vehicle has not yet stopped (the
stopping corridor shrinks as the vehicle slows, and a head trained on it released in front of the
rock it braked for at 4 m/s and braked again too late); the teacher brakes the same way. At a
standstill the corridor of the moment decides again: the vehicle creeps on until the hazard is in
its shortest corridor, or drives on past one it can steer around. With ``label_path`` the label's
corridor is the one swept along the path the vehicle then drove (known once the episode is over;
the teacher still brakes on the straight one), so a hazard the vehicle steers past is no reason to
brake and one the path runs into is, straight ahead or not.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write, write_json
from offroad_sim.learn.brake_head import (
    LAYOUTS,
    BrakeHead,
    BrakeHeadConfig,
    BrakeNet,
    GridBrakeNet,
    load_net,
    make_inputs,
    save_net,
)
from offroad_sim.learn.imitation import (
    drive_entry,
    renumber_episodes,
    run_in_order,
    worker_env,
    worker_policy,
)
from offroad_sim.rollout.pool import RunCost


@dataclass
class BrakeFrames:
    """Recorded head inputs with their labels.

    Attributes:
        inputs: ``{key: (N, ...)}`` of the layout's inputs (:class:`~.brake_head.BrakeInputs` or
            :class:`~.brake_head.GridInputs`).
        hazard: (N,) bool, the scorer's ``hazard_ahead`` at the state observed.
        distance_m: (N,) float32, ground-truth distance to the nearest hazard in the corridor [m] (inf).
        episode: (N,) int32 episode index.
        ahead_m: (N,) float32, distance to the nearest hazard in the latch's corridor (``LATCH_MARGIN_M``
            each side, ``MAX_CORRIDOR_M`` long) [m] (inf), which :func:`brake_labels`' latch follows;
            None in frames recorded before it was kept.
        path_m: (N,) float32, distance along the path the vehicle then drove to the nearest hazard in
            the label's corridor swept along it, within the stopping length of the step's speed [m]
            (inf: none; :meth:`~offroad_sim.envs.ground_truth.GroundTruth.driven_hazard_distance`);
            None in frames recorded before it was kept.
    """

    inputs: dict[str, np.ndarray]
    hazard: np.ndarray
    distance_m: np.ndarray
    episode: np.ndarray
    ahead_m: np.ndarray | None = None
    path_m: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.hazard)

    @classmethod
    def concat(cls, parts: list[BrakeFrames]) -> BrakeFrames:
        parts = [p for p in parts if len(p)]

        def joined(name: str) -> np.ndarray | None:  # an optional array: only if every part has it
            got = [getattr(p, name) for p in parts]
            return None if any(g is None for g in got) else np.concatenate(got)

        return cls({k: np.concatenate([p.inputs[k] for p in parts]) for k in parts[0].inputs},
                   np.concatenate([p.hazard for p in parts]), np.concatenate([p.distance_m for p in parts]),
                   renumber_episodes([p.episode for p in parts]), joined("ahead_m"), joined("path_m"))  # fmt: skip

    def save(self, path: str | Path) -> Path:
        arrays = {f"in_{k}": v for k, v in self.inputs.items()}
        for name in ("ahead_m", "path_m"):
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        return atomic_write(path, lambda p: np.savez_compressed(
            p.open("wb"), hazard=self.hazard, distance_m=self.distance_m, episode=self.episode, **arrays))  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> BrakeFrames:
        with np.load(path) as z:
            inputs = {k[3:]: z[k] for k in z.files if k.startswith("in_")}
            optional = {k: z[k] if k in z.files else None for k in ("ahead_m", "path_m")}
            return cls(inputs, z["hazard"], z["distance_m"], z["episode"], **optional)


# A latched target follows its hazard while the distance to the nearest one ahead grows by at most
# this between steps (sampling of the corridor, 0.1 m, and the vehicle's pitch) [m].
LATCH_TOLERANCE_M = 0.3
# ... in a corridor this much wider than the vehicle each side, MAX_CORRIDOR_M long: a hazard braked
# for at the corridor's edge drifts out of it and back as the heading wanders (a rock 5 m ahead moves
# 0.26 m sideways per 3 deg), and a head that releases then sees it again too late [m].
LATCH_MARGIN_M = 1.0
# ... and while the measured speed is at least this: from a standstill, the shortest corridor (4 m)
# holds a stop many times over [m/s].
LATCH_MIN_SPEED_MPS = 0.3


def latch(justified: np.ndarray, ahead_m: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """One episode's latched brake: on where ``justified`` is, and after it while the vehicle moves
    (``speed_mps`` >= ``LATCH_MIN_SPEED_MPS``) and the nearest hazard ahead (``ahead_m`` [m] per
    step, inf for none) is the one braked for, i.e. its distance has not grown by more than
    ``LATCH_TOLERANCE_M`` since the step before (it left the corridor, or another one further on is
    now nearest: off)."""
    out = np.asarray(justified, bool).copy()
    held = -math.inf  # the distance followed [m]; -inf: nothing latched
    for t in range(len(out)):
        d = float(ahead_m[t])
        if not out[t] and latch_holds(held, d, float(speed_mps[t])):
            out[t] = True
        held = d if out[t] and math.isfinite(d) else -math.inf
    return out


def latch_holds(held_m: float, ahead_m: float, speed_mps: float) -> bool:
    """One step of :func:`latch` after a latched one that followed a hazard ``held_m`` ahead [m]
    (-inf: none): whether the nearest hazard, now ``ahead_m`` ahead, is still it and the vehicle
    still moves at ``speed_mps``."""
    return ahead_m <= held_m + LATCH_TOLERANCE_M and speed_mps >= LATCH_MIN_SPEED_MPS


class BrakeRecorder:
    """Drives a base policy with a brake, and records the head's inputs and the label every step.

    The brake is the ground truth's (``head=None``: the teacher, braking while ``hazard_ahead``) or a
    :class:`BrakeHead`'s. It records the inputs of ``layout`` (the head's, with a head), built with the
    traversability settings ``config`` and hazard memory ``memory`` (layout 3: the pilot's under the
    rig). Its ``act`` follows the :class:`~offroad_sim.rollout.driver.Driver` protocol.
    """

    def __init__(self, policy, perception: str, head: BrakeHead | None = None, perception_config: str | None = None,
                 brake: float = -1.0, layout: int = 2, config=None, memory=None,
                 label_margin_m: float | None = None, label_latch: bool = False) -> None:  # fmt: skip
        from offroad_sim.envs.segmentation_obs import resolve_segmenter
        from offroad_sim.traversability import DEFAULT_CONFIG

        self.policy, self.head, self.brake = policy, head, brake
        self.layout = head.net.layout if head is not None else layout
        self.config, self.memory = config or DEFAULT_CONFIG, memory
        self.label_margin_m, self.label_latch = label_margin_m, label_latch
        self.truth = self.follow = None
        self.name = f"brake-recorder/{perception}/{'head' if head else 'teacher'}"
        self.segmenter = resolve_segmenter(perception, perception_config)
        self.frames: list[dict[str, np.ndarray]] = []
        self.hazard: list[bool] = []
        self.distance: list[float] = []
        self.ahead: list[float] = []

    def reset(self, env) -> None:
        from offroad_sim.envs.segmentation_obs import PolicyObservation, check_dict_space
        from offroad_sim.perception.runtime.segmenter import start_episode

        hw = check_dict_space(env.observation_space, "train-brake")
        start_episode(self.segmenter, int(env.unwrapped.world_seed))  # an error model's stream
        self.builder = PolicyObservation(self.policy.spec, hw)
        self.policy.reset()
        self.inputs = make_inputs(
            self.layout, hw, env.unwrapped.camera, self.config, self.memory, env.unwrapped.control_dt
        )
        if self.head is not None:
            self.head.reset()
        from offroad_sim.envs.ground_truth import MAX_CORRIDOR_M, GroundTruth
        from offroad_sim.vehicle import CORRIDOR

        world = env.unwrapped.world
        # the label's own corridor (else the scorer's, in info); also the width of the path's
        self.truth = GroundTruth(world, dataclasses.replace(CORRIDOR, margin_m=self.label_margin_m)
                                 if self.label_margin_m is not None else CORRIDOR)  # fmt: skip
        self.follow = GroundTruth(world, dataclasses.replace(CORRIDOR, margin_m=LATCH_MARGIN_M))
        self.follow_length_m = MAX_CORRIDOR_M
        self.frames, self.hazard, self.distance, self.ahead, self.poses = [], [], [], [], []
        self.braking = False

    def act(self, env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        from offroad_sim.envs.segmentation_obs import segment

        seg = segment(self.segmenter, obs)
        action = self.policy.act(self.builder.observe(seg, obs))
        x = self.inputs.observe(seg, obs, env.unwrapped.sensed.depth)
        self.frames.append(x)
        hazard, distance = bool(info["hazard_ahead"]), float(info["hazard_distance_m"])
        pose = (info["x"], info["y"], info["yaw"], info["speed_mps"])
        if self.label_margin_m is not None:  # the label's own corridor, narrower or wider than the scorer's
            status = self.truth.corridor_status(*pose)
            hazard, distance = status.hazard, status.hazard_distance_m
        ahead = self.follow.corridor_status(*pose, length_m=self.follow_length_m).hazard_distance_m
        brake = hazard or (  # the teacher's; with the latch it holds as the labels' does (:func:`latch`)
            self.label_latch and self.braking and math.isfinite(self.ahead[-1])
            and latch_holds(self.ahead[-1], ahead, float(x["speed"][0]))
        )  # fmt: skip
        self.hazard.append(hazard)
        self.distance.append(distance)
        self.ahead.append(ahead)
        self.poses.append(pose)
        if self.head is not None:
            self.head.step(x)
            action[1] = self.head.command(action[1])
        elif brake:
            action[1] = min(float(action[1]), self.brake)
        self.braking = brake
        return action

    def path_distances(self) -> np.ndarray:
        """After the episode: per step, the distance along the path then driven to the nearest
        hazard in the label's corridor swept along it, within the stopping length of the step's
        speed [m] (inf: none; :attr:`BrakeFrames.path_m`)."""
        poses = np.asarray(self.poses, float).reshape(-1, 4)
        x, y, yaw, v = poses.T
        return np.array([self.truth.driven_hazard_distance(x[t:], y[t:], yaw[t:], self.truth.corridor.length_m(v[t]))
                         for t in range(len(poses))], np.float32)  # fmt: skip


def record_job(job: dict[str, Any]) -> dict[str, Any]:
    """One recorded episode in a pool worker: ``scenario``, ``seed``, ``case`` (or None), ``policy``
    (folder or ``default``), ``perception``, ``rig``, ``camera_px``, ``head`` (a policy folder whose
    head's network brakes with the settings ``head_config``, or None for the teacher), ``layout``
    (the teacher's inputs), ``stop_patience_s``. Layout 3's grid is built with the pilot's
    traversability settings and memory under the rig (:class:`~offroad_sim.rollout.stack.Stack`)."""
    from offroad_sim.rollout.stack import Stack

    env = worker_env(job["scenario"], job["camera_px"], job["rig"])
    head = None
    if job["head"] is not None:  # the folder's network, braking with the run's settings
        net = worker_policy(job["head"]).brake_head.net
        head = BrakeHead(net, BrakeHeadConfig(**job["head_config"]))
    stack = Stack("brake-recorder", job["perception"], rig=job["rig"], camera_px=job["camera_px"])
    driver = BrakeRecorder(
        worker_policy(job["policy"]), job["perception"], head, job.get("perception_config"),
        layout=job.get("layout", 2), config=stack.traversability(), memory=stack.memory(),
        label_margin_m=job.get("label_margin_m"), label_latch=bool(job.get("label_latch", False)),
    )  # fmt: skip
    rec = drive_entry(env, driver, job)
    inputs = {k: np.stack([f[k] for f in driver.frames]) for k in driver.frames[0]}
    return {"inputs": inputs, "hazard": np.array(driver.hazard), "distance_m": np.array(driver.distance, np.float32),
            "ahead_m": np.array(driver.ahead, np.float32), "path_m": driver.path_distances(), "score": rec.score}  # fmt: skip


def record_frames(jobs: list[dict[str, Any]], workers: int, desc: str) -> tuple[BrakeFrames, list[dict]]:
    """Runs :func:`record_job` jobs in the worker pool; the frames in job order and each episode's score.

    Raises:
        RuntimeError: a job failed (its error is in the message).
    """
    results = run_in_order(record_job, jobs, workers, desc, "brake frames")
    parts = [BrakeFrames(r["inputs"], r["hazard"], r["distance_m"], np.zeros(len(r["hazard"]), np.int32), r["ahead_m"],
                         r["path_m"]) for r in results]  # fmt: skip
    return BrakeFrames.concat(parts), [r["score"] for r in results]


def round_driving(jobs: list[dict[str, Any]], scores: list[dict[str, Any]]) -> dict[str, Any]:
    """How a recorded round drove, from its jobs and their scores: on **hazard** episodes
    (rock_on_trail and stop cases: rocks, logs) how many there were, how many had a collision and
    how many stopped (a justified brake, no collision); on **clear** ones (the trails and the
    drive-through cases) the km, the phantom brakes and, on the trails, the goals reached. Round 0 is
    the teacher's (it brakes on the ground truth), round k the head of round k - 1's."""
    from offroad_sim.learn.mix import STOP_KINDS

    out = {"hazard_episodes": 0, "hazard_collisions": 0, "hazard_stops": 0, "clear_episodes": 0, "clear_km": 0.0,
           "phantom_brakes": 0, "trail_episodes": 0, "trail_goals": 0}  # fmt: skip
    for job, score in zip(jobs, scores, strict=True):
        case = job.get("case")
        if job["scenario"] == "rock_on_trail" or (case and case["place"]["kind"] in STOP_KINDS):
            out["hazard_episodes"] += 1
            hit = score["collisions"] > 0
            out["hazard_collisions"] += int(hit)
            out["hazard_stops"] += int(not hit and score["justified_brakes"] > 0)
            continue
        out["clear_episodes"] += 1
        out["clear_km"] += score["distance_m"] / 1000.0
        out["phantom_brakes"] += score["phantom_brakes"]
        if case is None:
            out["trail_episodes"] += 1
            out["trail_goals"] += int(bool(score["success"]))
    return out


def plot_rounds(out: Path, rounds: list[dict[str, Any]]) -> Path:
    """``rounds.png``: per DAgger round, how the round's recordings drove (:func:`round_driving`:
    rocks hit and stopped for, phantom brakes per km, trail goals) and the fitted head's recall and
    false positives per clear frame at p >= 0.9 on the held-out episodes."""
    import matplotlib.pyplot as plt

    from offroad_sim.io import save_figure

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    drove = [(r["round"], r["driving"]) for r in rounds if r.get("driving")]
    k = [i for i, _ in drove]
    share = lambda d, key, n: d[key] / max(d[n], 1)  # noqa: E731
    axes[0].plot(
        k,
        [share(d, "hazard_collisions", "hazard_episodes") for _, d in drove],
        "o-",
        label="hazard episodes with a collision",
    )
    axes[0].plot(
        k,
        [share(d, "hazard_stops", "hazard_episodes") for _, d in drove],
        "o-",
        label="hazard episodes stopped",
    )
    axes[0].plot(k, [share(d, "trail_goals", "trail_episodes") for _, d in drove], "o-", label="trail goals")
    axes[0].set(title="recorded driving (round 0: the teacher)", xlabel="round (driven by the previous round's head)",
                ylim=(-0.05, 1.05))  # fmt: skip
    axes[0].legend(fontsize=8)
    axes[1].plot(k, [d["phantom_brakes"] / max(d["clear_km"], 0.01) for _, d in drove], "o-")
    axes[1].set(title="phantom brakes per km on clear episodes", xlabel="round")
    fits = [(r["round"], next(h for h in r["history"] if h.get("kept"))) for r in rounds if r.get("history")]
    at = lambda h: next(v for v in h["val"] if v["threshold"] == 0.9)  # noqa: E731
    axes[2].plot([i for i, _ in fits], [at(h)["recall"] for _, h in fits], "o-", label="recall at p >= 0.9")
    axes[2].plot([i for i, _ in fits], [100 * at(h)["false_positive_rate"] for _, h in fits], "o-",
                 label="false positives per clear frame [%]")  # fmt: skip
    axes[2].set(
        title="the head fitted after the round (held-out episodes)", xlabel="round (fitted on rounds 0..k)"
    )
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xticks(sorted({r["round"] for r in rounds}))
    fig.tight_layout()
    return save_figure(Path(out) / "rounds.png", fig)


def _batch(net, frames: BrakeFrames, idx: np.ndarray) -> dict[str, torch.Tensor]:
    missing = [k for k in net.input_keys if k not in frames.inputs]
    if missing:
        raise InputError(f"brake frames: a layout-{net.layout} head needs inputs {missing}, the frames hold "
                         f"{sorted(frames.inputs)} (recorded for another layout)")  # fmt: skip
    return {k: torch.as_tensor(frames.inputs[k][idx]) for k in net.input_keys}


def predict(
    net: BrakeNet | GridBrakeNet, frames: BrakeFrames, idx: np.ndarray | None = None, batch: int = 512
) -> np.ndarray:
    """Hazard probabilities of ``frames`` (or of the rows ``idx``)."""
    idx = np.arange(len(frames)) if idx is None else idx
    out = np.empty(len(idx), np.float32)
    net.eval()
    with torch.no_grad():
        for s in range(0, len(idx), batch):
            out[s : s + batch] = torch.sigmoid(net(**_batch(net, frames, idx[s : s + batch]))).numpy()
    return out


def rates(prob: np.ndarray, hazard: np.ndarray, threshold: float) -> dict[str, float]:
    """Recall (share of hazard frames at or above ``threshold``) and false-positive rate (share of clear
    frames at or above it)."""
    pos, neg = hazard.astype(bool), ~hazard.astype(bool)
    hit = prob >= threshold
    return {"threshold": threshold, "recall": float(hit[pos].mean()) if pos.any() else float("nan"),
            "false_positive_rate": float(hit[neg].mean()) if neg.any() else float("nan")}  # fmt: skip


def lead_steps(latency_ms: float, control_dt_s: float) -> int:
    """Control steps from a frame to the step whose end its command acts at, less one: a command
    computed at step t acts ``latency_ms`` later, and the scorer judges its onset at the end of step
    ``t + lead + 1`` from the corridor at ``t + lead`` and ``t + lead + 1``."""
    return int(math.floor(latency_ms / 1000.0 / control_dt_s + 1e-9))


def brake_labels(frames: BrakeFrames, lead: int, latched: bool = False, path: bool = False) -> np.ndarray:
    """The head's target per frame: whether a brake commanded now would be judged justified, i.e. the
    corridor holds a hazard at step ``t + lead`` or ``t + lead + 1`` of the same episode (an
    episode's last value stands for the steps past its end). A hazard that lasts one step before the
    command acts is no reason to brake. ``latched``: and after such a frame while its hazard stays
    ahead and the vehicle moves at step ``t + lead`` (:func:`latch`, on the measured speed the head
    reads). ``path``: the corridor is the one swept along the path the vehicle then drove
    (:attr:`BrakeFrames.path_m`) instead of the straight one the scorer tests.

    Raises:
        InputError: ``latched`` on frames recorded without ``ahead_m``, ``path`` without ``path_m``.
    """
    for wanted, name in ((latched, "ahead_m"), (path, "path_m")):
        if wanted and getattr(frames, name) is None:
            raise InputError(f"brake labels: these frames were recorded without {name}; record them again")
    hazard = np.isfinite(frames.path_m) if path else frames.hazard
    out = np.zeros(len(frames), bool)
    for ep in np.unique(frames.episode):
        idx = np.flatnonzero(frames.episode == ep)
        h = hazard[idx]
        n = len(h)
        at = np.minimum(np.arange(n) + lead, n - 1)
        out[idx] = h[at] | h[np.minimum(at + 1, n - 1)]
        if latched:
            out[idx] = latch(out[idx], frames.ahead_m[idx][at], frames.inputs["speed"][idx].reshape(n)[at])
    return out


def fit(
    frames: BrakeFrames, *, camera: tuple = (128, 128, 60.0, 12.0, 1.6), lead: int = 0, epochs: int = 8, batch_size: int = 128, lr: float = 1e-3,
    weight_decay: float = 1e-4, val_fraction: float = 0.15, seed: int = 0, net: BrakeNet | GridBrakeNet | None = None,
    progress: bool = True, layout: int = 2, latched: bool = False, path: bool = False,
) -> tuple[BrakeNet | GridBrakeNet, list[dict[str, Any]]]:  # fmt: skip
    """Trains a :class:`BrakeNet` (``layout`` 1, 2) or :class:`GridBrakeNet` (3) on ``frames`` against :func:`brake_labels` (binary cross-entropy,
    positives weighed by the class ratio; each batch mirrored left-right at random, the corridor's
    band being symmetric; Adam with the learning rate annealed to 0 on a cosine); episodes split into train and validation, and the epoch with the lowest
    validation loss is kept (the nets overfit the few hundred episodes of a run within a few epochs).
    Returns the net and per-epoch ``{"epoch", "train_loss", "val_loss", "val": [rates at 0.5, 0.7,
    0.9, 0.95]}``, with ``"kept": True`` on the epoch returned."""
    from tqdm import tqdm

    target = brake_labels(frames, lead, latched, path)
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    episodes = np.unique(frames.episode)
    val_eps = rng.choice(episodes, size=max(1, int(len(episodes) * val_fraction)), replace=False)
    is_val = np.isin(frames.episode, val_eps)
    train_idx, val_idx = np.flatnonzero(~is_val), np.flatnonzero(is_val)
    if len(episodes) < 2:  # one episode: it is both (``val_on_train`` in the history says so)
        train_idx = val_idx
    if net is None and layout == 3:
        nx, ny = frames.inputs["grid"].shape[2:] if "grid" in frames.inputs else (0, 0)
        net = GridBrakeNet(int(nx), int(ny), camera=camera)
    elif net is None:
        h, w = frames.inputs["labels"].shape[2:] if "labels" in frames.inputs else (0, 0)
        net = BrakeNet(int(h), int(w), camera, layout=layout)
    _batch(net, frames, np.zeros(0, np.intp))  # the frames are of the net's layout
    labels = torch.as_tensor(target.astype(np.float32))
    pos = float(target[train_idx].mean())
    pos_weight = torch.tensor((1.0 - pos) / max(pos, 1e-3))
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    steps_per_epoch = math.ceil(len(train_idx) / batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs * steps_per_epoch))
    history: list[dict[str, Any]] = []
    best: tuple[float, dict[str, torch.Tensor]] | None = None
    for epoch in tqdm(range(epochs), desc="brake head", unit="epoch", disable=not progress):
        net.train()
        order = rng.permutation(train_idx)
        total = 0.0
        for s in range(0, len(order), batch_size):
            idx = order[s : s + batch_size]
            b = _batch(net, frames, idx)
            if rng.random() < 0.5:
                b = net.mirror(b)
            logit = net(**b)
            loss = F.binary_cross_entropy_with_logits(logit, labels[idx], pos_weight=pos_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            schedule.step()
            total += loss.item() * len(idx)
        prob = predict(net, frames, val_idx)
        y = target[val_idx]
        val_loss = float(F.binary_cross_entropy(torch.as_tensor(prob).clamp(1e-6, 1 - 1e-6),
                                                torch.as_tensor(y.astype(np.float32))))  # fmt: skip
        history.append({"epoch": epoch + 1, "train_loss": total / max(len(train_idx), 1), "val_loss": val_loss,
                        "val": [rates(prob, y, t) for t in (0.5, 0.7, 0.9, 0.95)],
                        "val_on_train": len(episodes) < 2, "lr_end": schedule.get_last_lr()[0]})  # fmt: skip
        if best is None or val_loss < best[0]:
            best = (val_loss, {k: v.detach().clone() for k, v in net.state_dict().items()})
            kept = epoch
    net.load_state_dict(best[1])
    history[kept]["kept"] = True
    net.eval()
    return net, history


# --- the training run (``offroad-sim train-brake``) ---------------------------------------------


@dataclass(frozen=True)
class BrakeTrainConfig:
    """A ``train-brake`` run: see :func:`train_brake`. ``seeds`` is a half-open world-seed range."""

    out: Path
    policy: str = "default"
    perception: str = "default"
    perception_config: str | None = None
    rig: str = "zed2i"
    mix: str = "rock_on_trail=3,cases=3,trail_rough=1,shadow_trail=1,trail_easy=1"
    seeds: tuple[int, int] = (23000, 24000)
    episodes: int = 120
    rounds: int = 2
    epochs: int = 8
    warm_epochs: int | None = None
    draft_epochs: int | None = None
    workers: int = 2
    camera_px: int = 128
    seed: int = 0
    layout: int = 2
    label_margin_m: float | None = None
    label_latch: bool = False
    label_path: bool = False
    head: BrakeHeadConfig = BrakeHeadConfig()
    stop_patience_s: float = 4.0
    command: str = ""
    progress: bool = True

    def __post_init__(self) -> None:
        check_rounds_and_seeds(self)
        for flag, w in (("--warm-epochs", self.warm_epochs), ("--draft-epochs", self.draft_epochs)):
            if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
                raise InputError(f"{flag}: expected null or a whole number >= 1, got {w!r}")
        if self.warm_epochs is not None and self.draft_epochs is not None:
            raise InputError("--warm-epochs and --draft-epochs: give one of them (a warm fit's epochs are "
                             "--warm-epochs already)")  # fmt: skip
        m = self.label_margin_m
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float)) or not 0.0 <= m <= 1.0):
            raise InputError(f"--label-margin: expected null or a margin in [0, 1] m, got {m!r}")
        if self.layout not in LAYOUTS:
            raise InputError(f"--layout: expected one of {', '.join(map(str, LAYOUTS))}, got {self.layout!r}")


def check_rounds_and_seeds(cfg: Any) -> None:
    """The checks a DAgger run's config shares (``train-brake``, ``train-steer``): ``episodes``,
    ``rounds``, ``epochs`` and ``workers`` whole numbers >= 1, ``seeds`` a range A:B with 0 <= A < B.

    Raises:
        InputError: naming the flag and the value.
    """
    for name in ("episodes", "rounds", "epochs", "workers"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InputError(f"--{name}: expected a whole number >= 1, got {v!r}")
    a, b = cfg.seeds
    if not 0 <= a < b:
        raise InputError(f"--seeds: expected A:B with 0 <= A < B, got {a}:{b}")


def write_policy_with_head(cfg: BrakeTrainConfig, net: BrakeNet, training: dict[str, Any]) -> Path:
    """``cfg.out`` as a policy folder: the base policy's model and ``policy.json`` with ``brake_head``
    (and ``brake_training``: what made it); the head's weights beside them. Each file atomically."""
    import shutil

    from offroad_sim.learn.policy import META_FILE, MODEL_FILE, read_policy_meta
    from offroad_sim.resources import policy_dir, policy_record

    base = policy_dir(cfg.policy)
    meta = read_policy_meta(base)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / MODEL_FILE).exists():
        atomic_write(out / MODEL_FILE, lambda p: shutil.copyfile(base / MODEL_FILE, p))
    save_net(net, out / cfg.head.file)
    meta = {**meta, "stage": "brake_head", "base_policy": policy_record(cfg.policy), "brake_head": cfg.head.to_dict(),
            "brake_training": training}  # fmt: skip
    write_json(out / META_FILE, meta)
    return out


def _earlier_runs(out: Path) -> dict[str, Any]:
    """What earlier (resumed) runs into ``out`` cost: ``{"wall_s", "cpu_s", "commands"}`` from its
    ``policy.json`` (``cpu_s`` None where an earlier run kept no CPU time, being older than the
    field)."""
    import json

    from offroad_sim.learn.policy import META_FILE

    try:
        training = json.loads((out / META_FILE).read_text()).get("brake_training") or {}
    except (OSError, ValueError):
        return {"wall_s": 0.0, "cpu_s": 0.0, "commands": []}
    commands = [*training.get("earlier_commands", []), training.get("command", "")]
    cpu = training.get("cpu_s", 0.0 if not training else None)
    return {"wall_s": float(training.get("wall_s", 0.0)), "cpu_s": None if cpu is None else float(cpu),
            "commands": [c for c in commands if c]}  # fmt: skip


def train_brake(cfg: BrakeTrainConfig) -> dict[str, Any]:
    """Records ``cfg.rounds`` rounds of ``cfg.episodes`` episodes of the base policy on the mix (round 0
    braking on the ground truth, each later round on the previous round's head), fits a head on all
    rounds so far after each (from scratch, or with ``cfg.warm_epochs`` from round 1 on starting
    from the previous round's head in ``cfg.out``; ``cfg.draft_epochs``: the fits before the last
    round's, whose heads only drive the next round's recording, train that many epochs from scratch,
    the last ``cfg.epochs``), and writes ``cfg.out`` as a policy folder. Resumed (``--resume``), a
    round whose frames are in ``OUT/frames`` is not recorded again, and one with a fit record
    (``round_K.fit.json``, written after its head) is not fit again; the record's ``wall_s`` adds
    up the runs, ``cpu_s`` their CPU time (this process and its pool workers,
    :func:`~offroad_sim.rollout.pool.cpu_seconds`; None once a run before it was kept is resumed),
    and ``earlier_commands`` lists theirs."""
    import json

    from tqdm import tqdm

    from offroad_sim.envs.trail_nav import DEFAULT_CONTROL_HZ
    from offroad_sim.learn.mix import ScenarioMix
    from offroad_sim.learn.train import demo_entries
    from offroad_sim.sensors.rig import MEASURED, load_rig
    from offroad_sim.sim.simulation import camera_spec_for
    from offroad_sim.world import load_scenario

    mix = ScenarioMix.parse(cfg.mix)
    spec = camera_spec_for(
        load_scenario(mix.scenarios[0] if mix.scenarios else "trail_easy"), cfg.camera_px, cfg.camera_px
    )
    camera = (spec.height, spec.width, spec.fovy_deg, spec.pitch_deg, spec.height_m)
    latency = load_rig(cfg.rig).latency_ms
    lead = lead_steps(0.0 if latency == MEASURED else float(latency), 1.0 / DEFAULT_CONTROL_HZ)
    out = Path(cfg.out)
    before = _earlier_runs(out)
    cost = RunCost(before["wall_s"], before["cpu_s"])
    parts, rounds, fitted = [], [], False
    for k in range(cfg.rounds):
        path = out / "frames" / f"round_{k}.npz"
        jobs = [{**entry, "policy": cfg.policy, "perception": cfg.perception, "rig": cfg.rig,
                 "perception_config": cfg.perception_config, "camera_px": cfg.camera_px, "head": None if k == 0 else str(out), "head_config": cfg.head.to_dict(), "layout": cfg.layout, "label_margin_m": cfg.label_margin_m,
                 "label_latch": cfg.label_latch, "stop_patience_s": cfg.stop_patience_s}
                for entry in demo_entries(mix, cfg.seeds, cfg.episodes, cfg.seed + k)]  # fmt: skip
        if not path.exists():
            frames, scores = record_frames(jobs, cfg.workers, f"brake frames round {k}")
            path.parent.mkdir(parents=True, exist_ok=True)
            frames.save(path)
            write_json(path.with_suffix(".scores.json"), scores)
        parts.append(BrakeFrames.load(path))
        for wanted, flag, name in (
            (cfg.label_latch, "--label-latch", "ahead_m"),
            (cfg.label_path, "--label-path", "path_m"),
        ):
            if wanted and getattr(parts[-1], name) is None:
                raise InputError(f"{flag}: {path} has no {name} (recorded without it); use another --out")
        driving = round_driving(jobs, json.loads(path.with_suffix(".scores.json").read_text()))
        fit_path = path.with_suffix(".fit.json")
        if fit_path.exists() or (out / "frames" / f"round_{k + 1}.npz").exists():
            # resumed: this round was fit (its head was written before its record) or is not needed again
            rounds.append(json.loads(fit_path.read_text()) if fit_path.exists() else
                          {"round": k, "frames": sum(len(f) for f in parts), "history": None})  # fmt: skip
            rounds[-1]["driving"] = driving
            continue
        data = BrakeFrames.concat(parts)
        warm = cfg.warm_epochs is not None and k > 0
        draft = cfg.draft_epochs is not None and k < cfg.rounds - 1
        epochs = cfg.warm_epochs if warm else cfg.draft_epochs if draft else cfg.epochs
        net, history = fit(
            data, camera=camera, lead=lead, epochs=epochs, seed=cfg.seed + k,
            progress=cfg.progress, layout=cfg.layout, latched=cfg.label_latch, path=cfg.label_path,
            net=load_net(out / cfg.head.file) if warm else None,
        )  # fmt: skip
        share = float(brake_labels(data, lead, cfg.label_latch, cfg.label_path).mean())
        rounds.append({"round": k, "frames": len(data), "target_share": share, "layout": net.layout,
                       "warm_start": warm, "epochs": epochs, "history": history, "driving": driving})  # fmt: skip
        last = next(h for h in history if h.get("kept"))["val"]
        tqdm.write(f"brake head round {k}: {len(data)} frames ({rounds[-1]['target_share']:.1%} brake), val "
                   + ", ".join(f"p>={r['threshold']:g}: recall {r['recall']:.3f} fp {r['false_positive_rate']:.4f}" for r in last))  # fmt: skip
        training = {"mix": mix.to_dict(), "seeds": f"{cfg.seeds[0]}:{cfg.seeds[1]}", "episodes_per_round": cfg.episodes,
                    "rounds": rounds, "perception": cfg.perception, "perception_config": cfg.perception_config, "rig": cfg.rig, "lead_steps": lead, "epochs": cfg.epochs, "warm_epochs": cfg.warm_epochs, "draft_epochs": cfg.draft_epochs, "label_margin_m": cfg.label_margin_m, "label_latch": cfg.label_latch, "label_path": cfg.label_path,
                    "latch": {"margin_m": LATCH_MARGIN_M, "tolerance_m": LATCH_TOLERANCE_M, "min_speed_mps": LATCH_MIN_SPEED_MPS} if cfg.label_latch else None,
                    **cost.totals(), "command": cfg.command,
                    "earlier_commands": before["commands"]}  # fmt: skip
        write_policy_with_head(cfg, net, training)
        fitted = True
        write_json(fit_path, rounds[-1])  # after the head: a round with a record has its head written
    if not fitted:  # a fit writes every round's driving into policy.json; a resume with none does not
        _record_driving(out, rounds)
    plot_rounds(out, rounds)
    return {"out": str(out), "rounds": rounds}


def _record_driving(out: Path, rounds: list[dict[str, Any]]) -> None:
    """Adds each round's ``driving`` to ``policy.json``'s ``brake_training.rounds`` (for a resumed run
    that fits nothing new, so that it still records how its rounds drove)."""
    import json

    from offroad_sim.learn.policy import META_FILE

    meta_path = out / META_FILE
    if not meta_path.exists():
        return
    meta = json.loads(meta_path.read_text())
    training = meta.get("brake_training") or {}
    by_round = {r["round"]: r["driving"] for r in rounds if r.get("driving")}
    for r in training.get("rounds", []):
        if r.get("round") in by_round:
            r["driving"] = by_round[r["round"]]
    write_json(meta_path, meta)
