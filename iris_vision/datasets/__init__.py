"""Datasets made from datasets: frames rendered from stored states, landmark codes from frames."""
