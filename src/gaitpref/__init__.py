"""gaitpref: Language-Guided Preference Learning for quadruped behaviours."""

import os as _os

# MuJoCo picks its offscreen GL backend when first imported; EGL (Debian's Mesa) works headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
