"""The JSON the API answers with: a candidate, a learned result, a saved behaviour, built from
the store's rows. Playback URLs name a rollout by its content hash."""

from __future__ import annotations

import json

from gaitpref.task.omega import COMPONENTS, Omega, describe

LABELS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"


def rollout_urls(digest: str) -> dict:
    return {"video_url": f"/api/rollouts/{digest}/poses",
            "poses_url": f"/api/rollouts/{digest}/poses",
            "mp4_url": f"/api/rollouts/{digest}/video.mp4",
            "rollout": digest}


def is_study(session) -> bool:
    return session["kind"].startswith("study")


def candidate_json(row, blind: bool = False) -> dict:
    """blind: a user-study set's candidate, without the rationale that names its source."""
    omega = Omega.from_sequence(json.loads(row["omega"]))
    return {"id": row["id"], "label": LABELS[row["idx"]], "index": row["idx"],
            "omega": omega.to_list(), "omega_words": describe(omega),
            "rationale": "" if blind else row["rationale"], **rollout_urls(row["rollout"]),
            "summary": json.loads(row["summary"])}


def result_json(row) -> dict:
    omega = Omega.from_sequence(json.loads(row["omega"]))
    deployed = Omega.from_sequence(json.loads(row["omega_deployed"]))
    return {"round": row["round"], "omega": omega.to_list(), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed),
            "gait_weights": dict(zip(COMPONENTS[2:], omega.to_list()[2:])),
            "uncertainty": json.loads(row["uncertainty"]), "loss": row["loss"],
            "accuracy": row["accuracy"], **rollout_urls(row["rollout"]),
            "summary": json.loads(row["summary"]), "created": row["created"]}


def behaviour_json(row) -> dict:
    deployed = Omega.from_sequence(json.loads(row["omega_deployed"]))
    # No session id: the library is public, and a session id is the key to change it.
    return {"id": row["id"], "name": row["name"], "round": row["round"],
            "description": row["description"],
            "omega": json.loads(row["omega"]), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed), "uncertainty": json.loads(row["uncertainty"]),
            **rollout_urls(row["rollout"]), "summary": json.loads(row["summary"]),
            "export_url": f"/api/behaviours/{row['id']}/export", "created": row["created"]}
