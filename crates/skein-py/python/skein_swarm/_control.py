"""Placeholder."""


def control(*args, **kwargs):
    raise NotImplementedError
