"""Record schema, readers and the grain input pipeline (no TensorFlow, no JAX)."""
