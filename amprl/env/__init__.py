"""The batched MuJoCo character environment and its Gymnasium wrappers."""
