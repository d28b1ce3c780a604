"""What both drivers share: seed padding, hyperparameter rows, history, progress, the result."""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import jax
import numpy as np

from jaxdqn.config import DQNConfig
from jaxdqn.dqn.agent import Plan, StepLog
from jaxdqn.dqn.update import Hyper
from jaxdqn.io.results import TrainResult

LOG_KINDS = ("loss", "q_mean", "epsilon")


def say_padding(num_seeds: int, num_padded: int, where: str) -> None:
    if num_padded != num_seeds and jax.process_index() == 0:
        print(
            f"jaxdqn: {num_seeds} seeds padded to {num_padded} ({where}); the padding is dropped",
            file=sys.stderr,
        )


def hyper_rows(
    config: DQNConfig, num_seeds: int, overrides: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """Each sweepable hyperparameter as one float32 value per seed row ``[S]``."""
    rows = {
        name: np.full(num_seeds, getattr(config, name), np.float32)
        for name in Hyper.__dataclass_fields__
    }
    rows.update({k: np.asarray(v, np.float32) for k, v in (overrides or {}).items()})
    return rows


def log_every(config: DQNConfig, log_interval: int | None) -> int:
    """Iterations per bin of the logged loss / Q / ε curves (about 500 bins by default)."""
    if log_interval:
        return max(1, log_interval // config.num_envs)
    return max(1, config.num_iterations // 500)


def log_steps(history: History, config: DQNConfig) -> np.ndarray:
    """The environment step at the end of each log bin ``[B]``."""
    return (np.arange(history.sums["loss"].shape[1]) + 1) * history.log_interval * config.num_envs


# --------------------------------------------------------------------------------------------
# Progress and history
# --------------------------------------------------------------------------------------------


class Progress:
    """A progress line on stderr: steps, env-steps/s over all seeds, recent return, ETA.

    The first line says the run is compiling; rate and ETA are those of the latest chunk, so
    that neither the compilation nor a pause of the process (a suspended job, say) counts
    in them beyond the chunk it fell in."""

    def __init__(self, total_steps: int, num_seeds: int, enabled: bool, start_step: int = 0):
        self.total = total_steps
        self.num_seeds = num_seeds
        self.enabled = enabled
        self.last: tuple[float, int] | None = None  # when the latest chunk ended, and its step
        self.start_step = start_step

    def compiling(self) -> None:
        self._print(f"step {self.start_step:,}/{self.total:,} | compiling ...")

    def update(self, step: int, recent_return: float, num_diverged: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed, done = (now - self.last[0], step - self.last[1]) if self.last else (0.0, 0)
        self.last = (now, step)
        rate = done / elapsed if elapsed > 0 and done > 0 else float("nan")
        eta = (self.total - step) / rate if rate > 0 else float("nan")
        eta_text = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--"
        rate_text = f"{rate * self.num_seeds:,.0f}" if math.isfinite(rate) else "--"
        line = (
            f"step {step:,}/{self.total:,} ({100 * step / self.total:5.1f}%) | "
            f"{rate_text} env-steps/s over {self.num_seeds} seeds | "
            f"mean recent return {recent_return:.2f} | ETA {eta_text}"
        )
        if num_diverged:
            line += f" | diverged: {num_diverged}"
        self._print(line)

    def _print(self, line: str) -> None:
        if not self.enabled:
            return
        if sys.stderr.isatty():
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and sys.stderr.isatty():
            print(file=sys.stderr, flush=True)
        self.enabled = False


class History:
    """Per-seed episode records and binned learner metrics, accumulated chunk by chunk."""

    def __init__(self, num_seeds: int, iterations: int, log_interval: int, num_envs: int):
        self.num_envs = num_envs
        self.log_interval = log_interval
        bins = -(-iterations // log_interval)
        self.sums = {k: np.zeros((num_seeds, bins)) for k in LOG_KINDS}
        self.counts = {k: np.zeros((num_seeds, bins)) for k in LOG_KINDS}
        self.returns: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.lengths: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.end_steps: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        #: Seconds of training this run has had, earlier processes included (a resumed run
        #: adds its own to the checkpoint's; ``nan`` when a checkpoint did not record it).
        self.wall_time = 0.0

    def add(self, logs: StepLog, t0: int) -> None:
        """``logs`` leaves ``[S, L, ...]`` for iterations ``t0 .. t0 + L - 1``."""
        length = logs.done.shape[1]
        bins = (t0 + np.arange(length)) // self.log_interval
        for name in LOG_KINDS:
            values = np.asarray(getattr(logs, name), np.float64)  # [S, L]
            valid = np.isfinite(values)
            for s in range(values.shape[0]):
                np.add.at(self.sums[name][s], bins[valid[s]], values[s][valid[s]])
                np.add.at(self.counts[name][s], bins[valid[s]], 1)
        done = np.asarray(logs.done)  # [S, L, E]
        for s in range(done.shape[0]):
            step_idx, _ = np.nonzero(done[s])
            self.returns[s].append(np.asarray(logs.episode_return[s])[done[s]])
            self.lengths[s].append(np.asarray(logs.episode_length[s])[done[s]])
            self.end_steps[s].append((t0 + step_idx + 1) * self.num_envs)

    def recent_return(self, window: int = 10) -> float:
        means = []
        for chunks in self.returns:
            values = np.concatenate(chunks) if chunks else np.zeros(0)
            if values.size:
                means.append(values[-window:].mean())
        return float(np.mean(means)) if means else float("nan")

    def state(self) -> dict[str, np.ndarray]:
        """Arrays that checkpoint the history exactly."""
        out: dict[str, np.ndarray] = {}
        for name in self.sums:
            out[f"sum_{name}"] = self.sums[name]
            out[f"count_{name}"] = self.counts[name]
        for kind in ("returns", "lengths", "end_steps"):
            lists = getattr(self, kind)
            flat = [np.concatenate(c) if c else np.zeros(0) for c in lists]
            out[f"{kind}_sizes"] = np.asarray([f.size for f in flat])
            out[f"{kind}_values"] = np.concatenate(flat) if flat else np.zeros(0)
        out["wall_time_s"] = np.float64(self.wall_time)
        return out

    def restore(self, data: dict[str, np.ndarray]) -> None:
        for name in self.sums:
            if np.shape(data[f"sum_{name}"]) != self.sums[name].shape:
                raise ValueError(f"checkpoint history: sum_{name} has another shape")
            self.sums[name] = np.array(data[f"sum_{name}"])
            self.counts[name] = np.array(data[f"count_{name}"])
        for kind in ("returns", "lengths", "end_steps"):
            sizes = data[f"{kind}_sizes"]
            values = np.split(data[f"{kind}_values"], np.cumsum(sizes)[:-1])
            setattr(self, kind, [[v] for v in values])
        wall = np.asarray(data.get("wall_time_s", np.nan), np.float64)
        if wall.shape != () or not (np.isnan(wall) or 0 <= wall < np.inf):
            raise ValueError(f"checkpoint history: wall_time_s is {wall!r}, not a duration")
        self.wall_time = float(wall)

    def padded(self, kind: str, dtype: Any) -> np.ndarray:
        lists = [np.concatenate(c) if c else np.zeros(0) for c in getattr(self, kind)]
        width = max((x.size for x in lists), default=0)
        fill = np.nan if np.issubdtype(dtype, np.floating) else -1
        out = np.full((len(lists), width), fill, dtype=dtype)
        for i, x in enumerate(lists):
            out[i, : x.size] = x
        return out

    def means(self, name: str) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sums[name] / self.counts[name]


def make_result(
    *,
    env_id: str,
    plan: Plan,
    seeds: np.ndarray,
    history: History,
    final: dict[str, Any],
    hyperparams: dict[str, np.ndarray],
    wall_time: float,
    env: Any = None,
    env_params: Any = None,
    env_object: Any = None,
) -> TrainResult:
    """A ``TrainResult`` from a run's history and the final per-seed arrays ``final``
    (``params``, ``eval_returns``, ``diverged``, ``diverged_step``), with the environment it
    trained on (``env``: its record, ``env_params``: their values, ``env_object``: the
    object itself)."""
    num_envs = plan.config.num_envs
    return TrainResult(
        env_id=env_id,
        config=plan.config,
        seeds=seeds,
        episode_returns=history.padded("returns", np.float32),
        episode_lengths=history.padded("lengths", np.int64),
        episode_end_steps=history.padded("end_steps", np.int64),
        log_steps=(np.arange(history.sums["loss"].shape[1]) + 1) * history.log_interval * num_envs,
        loss=history.means("loss"),
        q_mean=history.means("q_mean"),
        epsilon=history.means("epsilon"),
        eval_steps=(np.arange(plan.num_evals) + 1) * plan.eval_every * num_envs,
        eval_episode_returns=np.asarray(final["eval_returns"]),
        diverged=np.asarray(final["diverged"]),
        diverged_step=np.asarray(final["diverged_step"]),
        params=final["params"],
        hyperparams={k: np.asarray(v) for k, v in hyperparams.items()},
        wall_time=wall_time,
        env=env,
        env_params=env_params,
        env_object=env_object,
    )
