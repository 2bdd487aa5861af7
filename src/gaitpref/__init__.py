"""gaitpref: Language-Guided Preference Learning for quadruped behaviours."""

__version__ = "0.1.0"
