"""Placeholder."""


def analyze(*args, **kwargs):
    raise NotImplementedError
