"""Policies to shield and compare: privileged experts, baselines, learned policies."""
