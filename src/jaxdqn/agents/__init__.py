"""Learners' building blocks: networks, the replay buffer, the DQN update, exploration."""
