"""amprl: Adversarial Motion Priors for MuJoCo characters."""

__version__ = "0.1.0"
