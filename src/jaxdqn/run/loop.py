"""The chunk loop, written once for both drivers.

A driver (``device.DeviceRun``, ``host.HostRun``) runs chunks of steps and hands back their
logs; this loop does everything around them: the history, progress, TensorBoard, the
checkpoint hook, the callback, an interrupt, the final evaluation's logging and the result,
made here, once, with the environment it trained on.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Protocol

import jax
import numpy as np

from jaxdqn import interrupts
from jaxdqn.dqn.agent import Plan, StepLog
from jaxdqn.io.results import TrainResult
from jaxdqn.options import RunOptions
from jaxdqn.run.common import History, Progress, log_every, log_steps, make_result


class Driver(Protocol):
    """What the loop asks of a driver (``device.DeviceRun``, ``host.HostRun``)."""

    plan: Plan
    env_id: str
    seeds: np.ndarray  # [S]
    hyper_values: dict[str, np.ndarray]  # the sweepable values per seed row [S]
    #: What the result records of the environment: ``env``, ``env_params``, ``env_object``.
    result_env: dict[str, Any]
    #: Dispatch the next chunk before reading this one's logs (the device runs them async).
    overlaps: bool
    #: Save a checkpoint after every chunk (and on an interrupt): ``keep_for_checkpoint``
    #: and ``save`` are called only then.
    checkpoints: bool

    def start(self, history: History) -> int:
        """Make (or restore) the initial state; the step it starts from."""
        ...

    def submit(self, t0: int, t1: int) -> None:
        """Run steps ``t0 .. t1 - 1`` (or dispatch them)."""
        ...

    def collect(self) -> tuple[StepLog, int]:
        """The oldest submitted chunk's logs (leaves ``[S, L, ...]``) and the seeds diverged."""
        ...

    def keep_for_checkpoint(self) -> None:
        """Copy the state a checkpoint needs before the next chunk can overwrite it."""
        ...

    def save(self, t: int, history: History) -> None:
        """Write the checkpoint of step ``t``."""
        ...

    def finish(self) -> dict[str, Any]:
        """The final ``params``, ``diverged``, ``diverged_step`` and ``eval_returns``."""
        ...

    def close(self) -> None: ...


def chunk_length(iterations: int, target: int) -> int:
    """A chunk length near ``target`` that divides ``iterations`` (one compilation)."""
    target = max(1, min(target, iterations))
    for length in range(target, max(target // 4, 1) - 1, -1):
        if iterations % length == 0:
            return length
    return target


def run(driver: Driver, options: RunOptions) -> TrainResult:
    """Run ``driver`` from its start to the end and make the result.

    An overlapping driver runs the next chunk while this one's logs are read; an interrupt
    still records and checkpoints the chunk that finished before it is raised again.
    """
    config, plan = driver.plan.config, driver.plan
    iterations, num_envs = config.num_iterations, config.num_envs
    target = (
        max(1, iterations // 20)
        if options.chunk_steps is None
        else max(1, options.chunk_steps // num_envs)
    )
    length = chunk_length(iterations, target)
    tensorboard = _tensorboard(options)
    try:
        history = History(
            len(driver.seeds), iterations, log_every(config, options.log_interval), num_envs
        )
        t = driver.start(history)
        bar = Progress(
            config.total_timesteps,
            len(driver.seeds),
            options.progress and jax.process_index() == 0,
            start_step=t * num_envs,
        )
        # Training time: a resumed run's earlier processes' (from the checkpoint) and this one's.
        wall_before, wall_start = history.wall_time, time.perf_counter()
        bar.compiling()
        reached = t
        try:
            with interrupts.counting():
                ctrl_c = interrupts.baseline()
                pending = (t, min(t + length, iterations)) if t < iterations else None
                if pending:
                    driver.submit(*pending)
                while pending is not None:
                    t0, t1 = pending
                    following = (t1, min(t1 + length, iterations)) if t1 < iterations else None
                    interrupted = False
                    try:
                        if driver.overlaps:
                            if driver.checkpoints:
                                driver.keep_for_checkpoint()
                            if following:
                                driver.submit(*following)
                        logs, num_diverged = driver.collect()
                    except KeyboardInterrupt:
                        if not driver.checkpoints:
                            raise
                        interrupted = True
                        driver.keep_for_checkpoint()  # not overwritten: the interrupt came first
                        logs, num_diverged = driver.collect()
                    history.add(logs, t0)
                    if tensorboard is not None and jax.process_index() == 0:
                        tensorboard.write(history, log_steps(history, config), t1)
                    bar.update(t1 * num_envs, history.recent_return(), num_diverged)
                    if driver.checkpoints:
                        history.wall_time = wall_before + time.perf_counter() - wall_start
                        driver.save(t1, history)
                    reached = t1
                    if interrupted:
                        raise KeyboardInterrupt
                    interrupts.check(since=ctrl_c)  # one a library swallowed: stop here
                    if options.callback is not None:
                        options.callback(t1 * num_envs)
                    if not driver.overlaps and following:
                        driver.submit(*following)
                    pending = following
        except KeyboardInterrupt:
            bar.close()
            where = ""
            if driver.checkpoints:
                where = f"; resume with resume=True from {options.checkpoint_dir}"
            print(f"jaxdqn: interrupted at step {reached * num_envs:,}{where}", file=sys.stderr)
            raise
        finally:
            bar.close()
        wall_time = wall_before + time.perf_counter() - wall_start
        final = driver.finish()
        if tensorboard is not None and jax.process_index() == 0:
            eval_steps = (np.arange(plan.num_evals) + 1) * plan.eval_every * num_envs
            tensorboard.write_evaluations(eval_steps, final["eval_returns"].mean(-1))
        return make_result(
            env_id=driver.env_id,
            plan=plan,
            seeds=driver.seeds,
            history=history,
            final=final,
            hyperparams=driver.hyper_values,
            wall_time=wall_time,
            **driver.result_env,
        )
    finally:
        driver.close()
        if tensorboard is not None:
            tensorboard.close()


def _tensorboard(options: RunOptions) -> Any:
    if options.tensorboard is None:
        return None
    from jaxdqn.io.tblog import TensorBoardLog

    return TensorBoardLog(options.tensorboard, per_seed=options.tensorboard_per_seed)
