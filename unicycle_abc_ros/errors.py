"""The package's exceptions: one base class, subclasses that also derive from a builtin."""

from __future__ import annotations

__all__ = ['BagError', 'ConfigError', 'SingularityError', 'UnicycleAbcError']


class UnicycleAbcError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(UnicycleAbcError, ValueError):
    """A parameter, gain, limit or scenario value is invalid."""


class SingularityError(UnicycleAbcError, ArithmeticError):
    """The unguarded law was evaluated where w_bar = k1*theta_e + omega_hat is zero."""


class BagError(UnicycleAbcError, OSError):
    """A bag cannot be written or read: missing, truncated, empty, or lacking a topic."""
