"""Acrobot with DQN, Boltzmann against ε-greedy exploration (``docs/seed-systems.md`` §5): the
course paper trains one Keras-RL DQN with a Boltzmann policy (softmax over Q) and shows the
score per episode becoming less negative. Here both explorations run over the same seeds on
the pure-JAX ``Acrobot-v1`` with Keras-RL's ``DQNAgent`` defaults (``KERAS_RL``; each value
says whose it is) and with the settings of Keras-RL's own example (``KERAS_RL_EXAMPLE``),
scored two ways, as equals: the mean return of the first and the last 10 training episodes,
and the greedy return over 10 evaluation episodes after training (the paper's Figure 5 is
"score against episodes after training"). How far from uniform a Boltzmann policy acts is
measured on the trained networks (``greedy_mass``). ``ZOO_LIKE`` is a further config, this
project's, adapted from the RL Zoo's Acrobot DQN."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from scipy.special import softmax

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import (
    config_changes,
    format_ci,
    mean_difference_ci,
    plot_seed_curves,
    plot_step_curves,
)

DEFAULT_SEEDS = 16
ENV_ID = "Acrobot-v1"
EVAL_EPISODES = 10
FINAL_EPISODES = 10

#: Keras-RL 2's ``DQNAgent`` defaults, and Keras-RL's example where it has none. The paper
#: names ``DQNAgent``, ``BoltzmannQPolicy`` and ``SequentialMemory`` but none of their
#: arguments. Each value's source:
#: - ``DQNAgent``'s defaults: ``nb_steps_warmup=1000`` (learning_starts), ``train_interval=1``
#:   (train_freq), ``target_model_update=10000`` (a hard copy every 10,000 steps),
#:   ``gamma=0.99``, ``batch_size=32``, ``enable_double_dqn=False`` (keras-rl2's; keras-rl 1
#:   defaulted to True), ``delta_clip=inf`` (the loss is 0.5·error², the squared error
#:   jaxdqn's "mse" takes without the 0.5, which under Adam changes only the effective ε), no
#:   gradient clipping, Keras's Glorot-uniform weights and zero biases, and the policies
#:   ``BoltzmannQPolicy(tau=1)`` and, as the other arm, the default
#:   ``EpsGreedyQPolicy(eps=0.1)``: a constant ε.
#: - Keras-RL's ``examples/dqn_cartpole.py``, where ``DQNAgent`` has no default: Adam with
#:   learning rate 1e-3 and ``SequentialMemory(limit=50000)``. The example also sets
#:   ``nb_steps_warmup=10`` and ``target_model_update=1e-2`` (a soft update) and trains
#:   50,000 steps; this config keeps the defaults there.
#: - This project's: the budget, 200,000 steps (the paper gives none; the example's 50,000
#:   hold five hard target copies at the default period), the (24, 24) network (the paper's
#:   "two dense ReLU layers" give no widths), and bootstrapping through the 500-step time
#:   limit, which Keras-RL treats as termination.
KERAS_RL = DQNConfig(
    total_timesteps=200_000,
    learning_rate=1e-3,
    buffer_size=50_000,
    learning_starts=1_000,
    batch_size=32,
    train_freq=1,
    target_update_interval=10_000,
    tau=1.0,
    gamma=0.99,
    loss="mse",
    max_grad_norm=math.inf,
    double_dqn=False,
    net_arch=(24, 24),
    net_init="glorot",
    exploration_initial_eps=0.1,
    exploration_final_eps=0.1,
    random_warmup=False,  # Keras-RL's warm-up acts with the agent's policy, not uniformly
)
#: Keras-RL's own ``examples/dqn_cartpole.py`` (keras-rl/keras-rl), the nearest thing to a
#: run the paper could have copied: ``nb_steps_warmup=10`` (learning_starts),
#: ``target_model_update=1e-2`` (a soft update, θ⁻ ← 0.01·θ + 0.99·θ⁻ after every step),
#: ``nb_steps=50000``, with Adam 1e-3 and ``SequentialMemory(limit=50000)`` as above; its
#: policy is ``BoltzmannQPolicy()`` (τ = 1). The rest is ``KERAS_RL``'s: ``DQNAgent``'s
#: defaults and this project's (24, 24) network, and bootstrapping through the time limit.
KERAS_RL_EXAMPLE = KERAS_RL.replace(
    total_timesteps=50_000, learning_starts=10, target_update_interval=1, tau=1e-2
)
#: The alternative: this project's config, adapted from the RL Zoo's Acrobot DQN, which it
#: follows in learning rate, buffer, batch, target interval, train_freq and ε schedule but not
#: in learning_starts (the Zoo's 0), gradient_steps (the Zoo's -1) or widths (the Zoo's
#: [256, 256]; (64, 64) here, SB3's default).
ZOO_LIKE = DQNConfig(
    total_timesteps=100_000,
    learning_rate=6.3e-4,
    buffer_size=50_000,
    learning_starts=1_000,
    batch_size=128,
    target_update_interval=250,
    train_freq=4,
    gradient_steps=1,
    exploration_fraction=0.12,
    exploration_final_eps=0.1,
    net_arch=(64, 64),
    random_warmup=False,  # the committed runs' setting: the ε schedule from the first step
)
CONFIGS: dict[str, DQNConfig] = {
    "keras-rl": KERAS_RL,
    "keras-rl-example": KERAS_RL_EXAMPLE,
    "zoo-like": ZOO_LIKE,
}
ORIGINS: dict[str, str] = {
    "keras-rl": "Keras-RL's DQNAgent defaults where it has them, this project's choices "
    "elsewhere (`KERAS_RL` in experiments/acrobot.py says which is which); the paper gives "
    "no budget: 200,000 steps is this project's",
    "keras-rl-example": "the settings of Keras-RL's own `examples/dqn_cartpole.py` "
    "(`nb_steps_warmup=10`, `target_model_update=1e-2`, a soft update every step, 50,000 "
    "steps), `KERAS_RL`'s elsewhere (`KERAS_RL_EXAMPLE` in experiments/acrobot.py)",
    "zoo-like": "this project's config (`ZOO_LIKE`, adapted from the RL Zoo's Acrobot DQN)",
}
#: What ``run`` trains, each config with both explorations, and the prefix of its files.
RUN_CONFIGS: dict[str, str] = {"keras-rl": "", "keras-rl-example": "example_"}
#: States of the greedy-mass measure: uniform-random play from resets (where an agent that
#: has not learned to swing up spends its time), ``PROBE_CHAINS`` chains of ``PROBE_STEPS``.
PROBE_CHAINS, PROBE_STEPS, PROBE_SEED = 4, 500, 12345


def budgets(base: DQNConfig) -> dict[str, DQNConfig]:
    """``full`` is ``base``'s own budget (the paper gives none)."""
    steps = base.total_timesteps
    return {
        "full": base,
        "quick": base.replace(total_timesteps=steps * 2 // 5),
        "tiny": base.replace(
            total_timesteps=1_500,
            buffer_size=1_500,
            learning_starts=200,
            seed_group_size=2,
            target_update_interval=min(base.target_update_interval, 500),
        ),
    }


BUDGETS: dict[str, DQNConfig] = budgets(KERAS_RL)
#: The two arms: Keras-RL's BoltzmannQPolicy (τ = 1) and its ε-greedy policy (the config's ε).
METHODS: dict[str, dict] = {
    "boltzmann": {"exploration": "boltzmann", "temperature": 1.0},
    "epsilon_greedy": {"exploration": "linear"},
}


def labels(base: DQNConfig) -> dict[str, str]:
    start, end = base.exploration_initial_eps, base.exploration_final_eps
    eps = f"ε = {end:g}" if start == end else f"ε {start:g} → {end:g}"
    return {"boltzmann": "Boltzmann (τ = 1)", "epsilon_greedy": f"ε-greedy ({eps})"}


LABELS = labels(KERAS_RL)


def first_returns(result, episodes: int = FINAL_EPISODES) -> np.ndarray:
    """Mean return of each seed's first ``episodes`` training episodes, ``[S]``."""
    return np.nanmean(plots.returns_by_episode(result, episodes), axis=1)


def final_returns(result, episodes: int = FINAL_EPISODES) -> np.ndarray:
    """Mean return of each seed's last ``episodes`` finished training episodes, ``[S]``."""
    counts = result.episode_counts
    return np.array(
        [
            np.mean(result.episode_returns[s, max(0, c - episodes) : c]) if c else np.nan
            for s, c in enumerate(counts)
        ]
    )


def performance_profile(scores: np.ndarray, thresholds: np.ndarray, resamples: int = 2000):
    """Fraction of seeds scoring above each threshold, with a 95% bootstrap band over seeds."""
    scores = np.asarray(scores, np.float64)
    fraction = (scores[:, None] > thresholds[None]).mean(axis=0)
    rng = np.random.default_rng(0)
    picks = scores[rng.integers(0, scores.size, (resamples, scores.size))]
    boots = (picks[..., None] > thresholds).mean(axis=1)
    low, high = np.quantile(boots, [0.025, 0.975], axis=0)
    return fraction, low, high


def greedy_mass(result, states: np.ndarray, temperature: float = 1.0) -> dict[str, np.ndarray]:
    """How a Boltzmann policy over each seed's final Q-function acts on ``states``: per seed
    ``[S]``, the mean probability softmax(Q / τ) gives the greedy action (1/3 is uniform over
    Acrobot's three torques) and the median gap between the largest and smallest Q-value."""
    q = np.asarray(jaxdqn.q_values(result, states), np.float64)  # [S, N, 3]
    probabilities = softmax(q / temperature, axis=-1)
    return {
        "greedy_probability": probabilities.max(axis=-1).mean(axis=-1),
        "q_gap": np.median(q.max(axis=-1) - q.min(axis=-1), axis=-1),
    }


def probe_states(chains: int = PROBE_CHAINS, steps: int = PROBE_STEPS) -> np.ndarray:
    """``[chains · steps, 6]`` observations of uniform-random play from fixed keys."""
    env, params = jaxdqn.make(ENV_ID)

    def chain(key):
        obs, state = env.reset(jax.random.fold_in(key, 0), params)

        def step(carry, t):
            obs, state = carry
            key_action, key_step = jax.random.split(jax.random.fold_in(key, t + 1))
            action = jax.random.randint(key_action, (), 0, env.num_actions)
            next_obs, state, *_ = env.step(key_step, state, action, params)
            return (next_obs, state), obs

        return jax.lax.scan(step, (obs, state), jnp.arange(steps))[1]

    keys = jax.random.split(jax.random.key(PROBE_SEED), chains)
    return np.asarray(jax.jit(jax.vmap(chain))(keys)).reshape(chains * steps, -1)


def run(out: Outputs, seeds: int, scale: str, progress: bool) -> None:
    """Train both explorations under each of ``RUN_CONFIGS``, score every seed both ways,
    draw the figures, write the summary.

    Writes ``per_seed.csv`` (every config's seeds); per config, with its prefix,
    ``score_per_episode.png`` (moving averages over 10 and 50 episodes, mean over seeds with
    95% intervals), ``learning_curve.png`` (return against environment steps) and
    ``performance_profile.png``; ``summary.md``.
    """
    states = probe_states()
    sections, frames = [], []
    for name, prefix in RUN_CONFIGS.items():
        text, frame = run_config(out, name, seeds, scale, progress, prefix=prefix, states=states)
        sections.append(text)
        frames.append(frame)
    out.write_csv("per_seed.csv", pd.concat(frames, ignore_index=True))
    out.write_text("summary.md", "\n".join(sections))


def run_config(
    out: Outputs,
    name: str,
    seeds: int,
    scale: str,
    progress: bool,
    prefix: str = "",
    states: np.ndarray | None = None,
) -> tuple[str, pd.DataFrame]:
    """One of ``CONFIGS`` with both explorations: its figures (named with ``prefix``), and
    its summary section and per-seed rows, returned. Sub-runs are ``runs/<prefix><method>``."""
    base = budgets(CONFIGS[name])[scale]
    names = labels(base)
    results = _train_methods(out, base, seeds, progress, prefix)
    final = {m: final_returns(r) for m, r in results.items()}
    greedy = _greedy_returns(results)
    states = probe_states() if states is None else states
    mass = {m: greedy_mass(r, states) for m, r in results.items()}
    # Score per episode up to the episode every seed reached.
    shortest = int(min(r.episode_counts.min() for r in results.values()))
    _draw_score_per_episode(out, results, shortest, names, prefix)
    _draw_learning_curve(out, results, names, prefix)
    _draw_performance_profiles(out, final, greedy, names, prefix)
    text = _summary(scale, seeds, base, results, final, greedy, mass, shortest, names, name, prefix)
    return text, _per_seed(name, results, final, greedy, mass)


def _train_methods(out: Outputs, base: DQNConfig, seeds: int, progress: bool, prefix: str) -> dict:
    """``{method: TrainResult}``: ``base`` with each of ``METHODS``' explorations."""
    results = {}
    for method, changes in METHODS.items():
        config = base.replace(**changes)
        results[method] = out.train_run(
            prefix + method, lambda c=config: jaxdqn.train(c, ENV_ID, seeds, progress=progress)
        )
    return results


def _greedy_returns(results: dict) -> dict[str, np.ndarray]:
    """``{method: [S]}``: each seed's mean greedy return over ``EVAL_EPISODES`` episodes
    (``jaxdqn.evaluate``'s draw), which compares the learned Q-functions alone."""
    return {m: jaxdqn.evaluate(r, episodes=EVAL_EPISODES).mean(axis=1) for m, r in results.items()}


def _per_seed(name: str, results: dict, final: dict, greedy: dict, mass: dict) -> pd.DataFrame:
    rows = [
        pd.DataFrame(
            {
                "config": name,
                "exploration": method,
                "seed": result.seeds,
                "first_train_return": first_returns(result),
                "final_train_return": final[method],
                "greedy_eval_return": greedy[method],
                "boltzmann_greedy_probability": mass[method]["greedy_probability"],
                "median_q_gap": mass[method]["q_gap"],
                "train_episodes": result.episode_counts,
                "diverged": result.diverged,
            }
        )
        for method, result in results.items()
    ]
    return pd.concat(rows, ignore_index=True)


def _draw_score_per_episode(
    out: Outputs, results: dict, shortest: int, names: dict, prefix: str
) -> None:
    """The paper's figure: score per episode, as moving averages over 10 and 50 episodes."""
    fig, axes = plots.figure(6.0, 4.0, ncols=2)
    for ax, window in zip(axes[0], (10, 50), strict=True):
        curves = {
            names[m]: plots.moving_average(plots.returns_by_episode(r, shortest), window)
            for m, r in results.items()
        }
        plot_seed_curves(ax, np.arange(1, shortest + 1), curves, xlabel="episode", ylabel="score")
        ax.set_title(f"moving average over {window} episodes")
    fig.suptitle("Acrobot-v1: score per episode, mean over seeds, 95% bootstrap interval")
    out.save_figure(fig, f"{prefix}score_per_episode.png")


def _draw_learning_curve(out: Outputs, results: dict, names: dict, prefix: str) -> None:
    fig, axes = plots.figure()
    grid = {m: plots.returns_on_grid(r, num_points=50) for m, r in results.items()}
    plot_step_curves(axes[0, 0], grid, names, ylabel="return")
    axes[0, 0].set_title("Acrobot-v1: training return against steps")
    out.save_figure(fig, f"{prefix}learning_curve.png")


def _draw_performance_profiles(
    out: Outputs, final: dict, greedy: dict, names: dict, prefix: str
) -> None:
    thresholds = np.linspace(-500, 0, 101)
    fig, axes = plots.figure(9.0, 3.6, ncols=2)
    measures = (("last 10 training episodes", final), ("greedy evaluation", greedy))
    for ax, (name, scores) in zip(axes[0], measures, strict=True):
        for method, values in scores.items():
            fraction, low, high = performance_profile(values, thresholds)
            (line,) = ax.step(thresholds, fraction, where="post", label=names[method])
            ax.fill_between(thresholds, low, high, step="post", color=line.get_color(), alpha=0.2)
        ax.set_xlabel("score τ")
        ax.set_ylabel("fraction of seeds with score > τ")
        ax.set_title(f"performance profile: {name}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    out.save_figure(fig, f"{prefix}performance_profile.png")


TITLES = {
    "keras-rl": "Keras-RL's DQNAgent defaults",
    "keras-rl-example": "Keras-RL's example settings (soft target update, warm-up 10)",
    "zoo-like": "the zoo-like config",
}


def _summary(scale, seeds, base, results, final, greedy, mass, shortest, names, name, prefix):
    first = {m: first_returns(r) for m, r in results.items()}
    measures = (("first", first), ("final", final), ("greedy", greedy))
    summaries = {
        (kind, m): stats.summarize(values[m]) for kind, values in measures for m in METHODS
    }
    differences = {
        kind: mean_difference_ci(values["boltzmann"], values["epsilon_greedy"])
        for kind, values in measures
    }
    lines = [
        f"# Acrobot-v1: Boltzmann vs ε-greedy DQN, {TITLES[name]} ({scale} scale, "
        f"{seeds} seeds each)",
        "",
        f"Shared config: `{config_changes(base)}`: {ORIGINS[name]}. Boltzmann: softmax over Q / 1 "
        f"(Keras-RL's BoltzmannQPolicy); {names['epsilon_greedy']}. Two measures, as equals: "
        "the training episodes' score (the paper's figures of score per episode) and the "
        "greedy score after training (the paper's Figure 5 is score against episodes after "
        "training).",
        "",
        "| exploration | measure | mean [95% CI] | median [95% CI] | IQM [95% CI] | "
        "IQR | diverged |",
        "|---|---|---|---|---|---|---|",
    ]
    measure_names = {
        "first": f"first {FINAL_EPISODES} training episodes",
        "final": f"last {FINAL_EPISODES} training episodes",
        "greedy": f"greedy, {EVAL_EPISODES} episodes",
    }
    for (kind, method), summary in summaries.items():
        measure = measure_names[kind]
        lines.append(
            f"| {names[method]} | {measure} | {format_ci(summary)} | "
            f"{format_ci(summary, 'median')} | {format_ci(summary, 'iqm')} | "
            f"{summary['q25']:.1f} – {summary['q75']:.1f} | "
            f"{int(np.sum(results[method].diverged))} |"
        )
    lines += [
        "",
        "Difference of means, Boltzmann − ε-greedy, 95% bootstrap interval (seeds resampled "
        "within each arm):",
        "",
    ]
    for kind, (difference, low, high) in differences.items():
        lines.append(f"- {measure_names[kind]}: {difference:+.1f} [{low:+.1f}, {high:+.1f}]")
    lines += ["", _mass_text(mass, names)]
    lines += ["", "## Finding", "", _finding(summaries, differences, results, mass, shortest)]
    lines += [
        "",
        f"Figures: `{prefix}score_per_episode.png`, `{prefix}learning_curve.png`, "
        f"`{prefix}performance_profile.png`; per-seed numbers `per_seed.csv`.",
    ]
    return "\n".join(lines) + "\n"


def _mass_text(mass: dict, names: dict) -> str:
    """The greedy-mass measure, mean [95% CI] over seeds per arm."""
    parts = []
    for method, values in mass.items():
        probability = stats.summarize(values["greedy_probability"])
        gap = stats.summarize(values["q_gap"])
        parts.append(
            f"{names[method]}'s networks {format_ci(probability, digits=3)}, median Q-gap "
            f"{format_ci(gap, digits=3)}"
        )
    return (
        f"How a Boltzmann policy (τ = 1) acts on the trained networks: on "
        f"{PROBE_CHAINS * PROBE_STEPS:,} states of uniform-random play, the mean probability "
        "softmax(Q / 1) gives the greedy torque (1/3 is uniform over the three torques), and "
        "the median over states of the largest minus the smallest Q-value; mean [95% CI] over "
        "seeds: " + "; ".join(parts) + "."
    )


def _finding(summaries, differences, results, mass, shortest: int) -> str:
    boltzmann = summaries[("final", "boltzmann")]
    epsilon = summaries[("final", "epsilon_greedy")]
    difference, low, high = differences["final"]
    first = {m: float(np.nanmean(first_returns(r))) for m, r in results.items()}
    if np.isfinite(low) and (low > 0 or high < 0):
        better = "Boltzmann" if difference > 0 else "ε-greedy"
        comparison = (
            f"{better} is ahead: the interval of the difference, [{low:+.1f}, {high:+.1f}], "
            "excludes 0"
        )
    else:
        comparison = (
            f"the two are not distinguishable at this number of seeds: the difference "
            f"{difference:+.1f} has the interval [{low:+.1f}, {high:+.1f}], which contains 0"
        )
    learned = all(
        summaries[("final", m)]["mean"] > first[m] + 50 for m in ("boltzmann", "epsilon_greedy")
    )
    trend = (
        "Both learn: the score per episode becomes less negative, as in the paper"
        if learned
        else "At this budget the score per episode does not clearly rise for both methods"
    )
    greedy_difference = differences["greedy"]
    explanation = ""
    if (
        np.isfinite(low)
        and high < 0
        and np.isfinite(greedy_difference[1])
        and greedy_difference[1] <= 0 <= greedy_difference[2]
    ):
        probability = float(np.mean(mass["boltzmann"]["greedy_probability"]))
        explanation = (
            " Greedy evaluation of the same networks does not separate the two, so the "
            "training gap is the behaviour policy's rather than what was learned: on the "
            f"Boltzmann arm's networks softmax(Q / 1) gives the greedy torque {probability:.3f} "
            "of its probability on average (1/3 is uniform)."
        )
    return (
        f"{trend} (mean of the first 10 episodes: Boltzmann {first['boltzmann']:.1f}, "
        f"ε-greedy {first['epsilon_greedy']:.1f}; of the last 10: Boltzmann "
        f"{boltzmann['mean']:.1f}, ε-greedy {epsilon['mean']:.1f}; the worst possible is "
        f"-500). On the final training score {comparison}. Greedy evaluation: Boltzmann "
        f"{summaries[('greedy', 'boltzmann')]['mean']:.1f}, ε-greedy "
        f"{summaries[('greedy', 'epsilon_greedy')]['mean']:.1f} (difference "
        f"{differences['greedy'][0]:+.1f} [{differences['greedy'][1]:+.1f}, "
        f"{differences['greedy'][2]:+.1f}]).{explanation} Every seed finished at least {shortest} "
        "episodes."
    )
