"""Placeholder."""


def sweep(*args, **kwargs):
    raise NotImplementedError
