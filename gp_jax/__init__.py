"""gp_jax: learning to see symbolic state from actions."""
