"""The algorithm: rollout collection, GAE, PPO, and the AMP discriminator — pure pieces with explicit inputs."""
