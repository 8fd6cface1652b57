"""evoplan-gym: Gymnasium benchmarks and STL safety shields for neuro-symbolic robot planning."""

__version__ = "0.1.0"
