"""Simulation: the physics core every simulated robot stands on (`physics`), the batched
training env over it (`vec_env`), trajectory records (`record`) and video (`render`). May
import `task`, `robot`, `files` and `errors`."""
