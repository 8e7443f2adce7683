"""DDPG (and TD3) for the bowing arm: networks, replay buffer, training and rollout."""
