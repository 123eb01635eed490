"""Scenarios, batch experiments, orchestration, recording, replay and analysis."""
