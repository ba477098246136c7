"""Simulator of participants making multimodal fetching requests."""
