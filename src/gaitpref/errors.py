"""Typed errors. Each carries a message meant for the user, printed without a traceback."""


class GaitprefError(Exception):
    """Base of every error the CLI reports as one line with exit code 2."""


class OmegaError(GaitprefError, ValueError):
    """A task vector omega is malformed: wrong length, not finite, or out of bounds."""


class TrajectoryError(GaitprefError):
    """A recorded trajectory is missing, unreadable, or inconsistent with others."""


class RankingError(GaitprefError, ValueError):
    """A ranking of rollouts is malformed."""


class ConfigError(GaitprefError, ValueError):
    """A configuration file or option is invalid."""


class ClusterError(GaitprefError):
    """Simulation work cannot run where it was sent: Ray is not installed, a cluster cannot be
    reached or joined, or a unit's workers keep dying under it."""


class WorkerLost(ClusterError):
    """A worker died while it ran a unit of work: that unit's result is lost (run it again)."""
