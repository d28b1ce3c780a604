"""Command-line options for tiny CLI training runs (shared by the CLI tests)."""

#: A tiny run's learner options; with ``--total-timesteps 400`` a run takes seconds.
TINY_LEARNER = ["--learning-starts", "100", "--seed_group_size", "2", "--net-arch", "16"]
#: ``TINY_LEARNER`` for 400 steps, two final evaluation episodes, no progress line.
TINY = ["--total-timesteps", "400", *TINY_LEARNER, "--eval-episodes-final", "2", "--quiet"]
