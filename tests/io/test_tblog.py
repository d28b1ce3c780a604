"""Live TensorBoard logs: scalars are in the event file while the run is still going."""

from __future__ import annotations

import struct

import numpy as np

import jaxdqn
from jaxdqn.stats import bootstrap_ci, bootstrap_mean_ci

CONFIG = jaxdqn.DQNConfig(
    total_timesteps=600, learning_starts=100, net_arch=(8,), seed_group_size=2, buffer_size=600
)


def read_scalars(directory) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in the TFRecord event files of ``directory``."""
    from tensorboardX.proto import event_pb2

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(directory.glob("events.out.tfevents.*")):
        data, pos = path.read_bytes(), 0
        while pos + 12 <= len(data):
            (length,) = struct.unpack("<Q", data[pos : pos + 8])
            record = data[pos + 12 : pos + 12 + length]
            pos += 12 + length + 4
            event = event_pb2.Event()
            event.ParseFromString(record)
            for value in event.summary.value:
                out.setdefault(value.tag, []).append((event.step, value.simple_value))
    return out


def test_scalars_are_written_as_chunks_finish(tmp_path):
    seen_during_run = []

    def after_chunk(step):
        runs = list(tmp_path.glob("DQN_*"))
        seen_during_run.append((step, read_scalars(runs[0]) if runs else {}))

    result = jaxdqn.train(
        CONFIG,
        "Tank-v0",
        seeds=4,
        progress=False,
        chunk_steps=200,
        callback=after_chunk,
        tensorboard=tmp_path,
        tensorboard_per_seed=True,
    )
    first_step, first = seen_during_run[0]
    assert first_step == 200 and "rollout/ep_rew_mean" in first
    assert max(step for step, _ in first["rollout/exploration_rate"]) <= 200
    final = read_scalars(tmp_path / "DQN_1")
    for tag in ("train/loss", "train/q_mean", "rollout/ep_rew_mean", "seed_3/train/loss"):
        assert tag in final, tag
    # The aggregate is the mean over seeds with summary.md's bootstrap interval.
    step, loss = final["train/loss"][-1]
    column = list(result.log_steps).index(step)
    per_seed = result.loss[:, column]
    np.testing.assert_allclose(loss, per_seed.mean(), rtol=1e-6)
    low = dict(final["train/loss_ci_low"])[step]
    np.testing.assert_allclose(low, bootstrap_ci(per_seed, np.mean)[0], rtol=1e-6)
    # A second run gets its own folder (in the first's chunks: no second compilation).
    jaxdqn.train(CONFIG, "Tank-v0", seeds=4, progress=False, chunk_steps=200, tensorboard=tmp_path)
    assert (tmp_path / "DQN_2").is_dir()


def test_vectorised_bootstrap_equals_the_summary_one():
    values = np.random.default_rng(3).normal(size=17)
    assert bootstrap_mean_ci(values) == bootstrap_ci(values, np.mean)
