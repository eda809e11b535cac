"""`train-policy` speed on the error model beside the oracle and the segmenter, one run on one machine:

    python tools/bench_error_model.py docs/bench_error_model.json

The same measurements as `offroad-sim bench` (`policy_training_env_steps_per_s`, the per-frame
costs), without the rest of the benchmark.
"""

import json
import os
import platform
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
from datetime import datetime, timezone

if __name__ == "__main__":
    import offroad_sim
    from offroad_sim.eval.bench import _median_ms, policy_training_env_steps_per_s
    from offroad_sim.perception.runtime.load import load_segmenter
    from offroad_sim.perception.runtime.resolve import make_segmenter
    from offroad_sim.sim.simulation import Simulation, camera_spec_for
    from offroad_sim.world import Pose2, generate_world

    world = generate_world("trail_easy", 0)
    sim = Simulation(world, camera_spec_for(world, 128, 128))
    sim.reset(Pose2(*world.trail.point_at(20.0)))
    frame = sim.render_front()
    seg = load_segmenter("default")
    truth = {"labels": frame.labels}
    errs = make_segmenter("oracle+errors", lambda: truth["labels"])
    out = {
        "measured": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "offroad_sim": offroad_sim.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "segmenter_default_128px_ms": _median_ms(lambda: seg.predict(frame.rgb), 30),
        "error_model_128px_ms": _median_ms(lambda: errs.predict(frame.rgb), 30),
        "train_policy": {},
    }
    for name, kw in (
        ("oracle", dict(perception="oracle")),
        ("oracle_errors_per_env", dict(perception="oracle+errors", batched=False)),
        ("oracle_errors_batched", dict(perception="oracle+errors")),
        ("default_per_env", dict(perception="default", batched=False)),
        ("default_batched_onnx", dict(perception="default", runtime="onnx")),
    ):
        r = policy_training_env_steps_per_s(timesteps=4096, **kw)
        out["train_policy"][name] = r
        print(name, round(r["env_steps_per_s"], 1), flush=True)
    path = sys.argv[1]
    with open(path, "w") as f:
        json.dump(out, f, indent=2)
    print(json.dumps({k: v for k, v in out.items() if k != "train_policy"}, indent=1))
