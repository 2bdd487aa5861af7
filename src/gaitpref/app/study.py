"""The former name of gaitpref.app.user_study (the app's user study with people; the
simulated study is gaitpref.study), kept so that scripts importing it keep working."""

from gaitpref.app.user_study import load_user_study as load_study

__all__ = ["load_study"]
