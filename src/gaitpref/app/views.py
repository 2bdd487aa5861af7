"""The JSON the API answers with: a candidate, a learned result, a saved behaviour, built from
the store's rows (or, while a request still simulates, from the values themselves). Playback
URLs name a rollout by its content hash.

Two pieces of wording live here, so the page only lays them out:
- a refine candidate's relation to the last result ("your last result", "a bit faster, head
  lower", "pacing instead"), computed from the two omegas alone, whichever rule chose the
  candidate;
- how sure the learned result is, per quantity: certainty = 1 - 2u/span, clipped to [0, 1],
  where u is the Laplace standard deviation of that component and span its range (u of half
  the range says nothing: 0; u = 0: 1); >= 0.7 "sure", >= 0.4 "fairly sure", else "unsure".
  A speed whose spread reaches past zero (|v| <= u) is "unsure" whatever its width: the
  direction itself is in doubt, and the words say so.
  The gait's certainty is its probability above chance where the learner gives one
  (`gait_probabilities`): (p - 1/3) / (2/3), so a three-way guess at 49 % reads "unsure", 65 %
  "fairly sure", 80 % "sure" (the probabilities are said once, in one sentence without nested
  brackets: "Most likely trotting (80 %), else pacing (15 %)."); else the margin between the
  two largest gait weights."""

from __future__ import annotations

import math
import re
from typing import Sequence

from gaitpref.task.omega import COMPONENTS, GAITS, LOWER, UPPER, Omega, describe

LABELS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
_SHOWN_AGAIN = re.compile(r"^shown again from round (\d+), where you ranked it (\d+\w\w)")


def shown_again_rationale(round_: int, place: int) -> str:
    """Why a refine round shows one of the last round's candidates again (read back by
    `candidate_fields` into the card's "again" note)."""
    suffix = "th" if 10 <= place % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(place % 10, "th")
    return f"shown again from round {round_}, where you ranked it {place}{suffix}: to compare with the new ones"


GAIT_ING = {"trot": "trotting", "pace": "pacing", "bound": "bounding"}

# relation thresholds: below these a difference is not worth a word
SAME_SPEED, BIG_SPEED = 0.02, 0.08  # m/s: "a bit faster" from 0.02, "faster" from 0.08
SAME_PITCH, BIG_PITCH = math.radians(2), math.radians(6)
STANDING = 0.05  # m/s: describe() calls slower than this standing in place

SURE, FAIRLY_SURE = 0.7, 0.4
CROSSES_ZERO = 0.3  # the most certainty a speed whose spread includes the other direction gets


def rollout_urls(digest: str) -> dict:
    """Where a rollout plays from: its poses file (poses_url; video_url is the same file under
    the name clients before poses_url read), its MP4 and its hash."""
    return {"video_url": f"/api/rollouts/{digest}/poses",
            "poses_url": f"/api/rollouts/{digest}/poses",
            "mp4_url": f"/api/rollouts/{digest}/video.mp4",
            "rollout": digest}


def is_user_study_set(session) -> bool:
    """Whether a session is one of a user-study trial's blinded sets (kind "study-lgpl" or
    "study-pl", as the database has always named them)."""
    return session["kind"].startswith("study")


# how a candidate relates to the last result ------------------------------------------------------
def relation_words(omega: Omega, last: Omega) -> str:
    """How `omega` differs from `last` (both as deployed: the gait that runs), in words."""
    omega, last = omega.deployed(), last.deployed()
    parts = []
    v, v0 = omega.velocity, last.velocity
    moving, was_moving = abs(v) >= STANDING, abs(v0) >= STANDING
    way = "forward" if v > 0 else "backward"
    if moving and was_moving and (v > 0) != (v0 > 0):
        parts.append(f"{way} instead")
    elif not moving and was_moving:
        parts.append("standing instead")
    elif moving and not was_moving:  # from standing, "faster" would not say which way
        parts.append(f"{'slowly ' if abs(v) < STANDING + BIG_SPEED else ''}{way} instead of standing")
    elif abs(abs(v) - abs(v0)) >= SAME_SPEED:
        faster = abs(v) > abs(v0)
        size = "a bit " if abs(abs(v) - abs(v0)) < BIG_SPEED else ""
        # backward, "faster" is a larger speed backward: said, so it is not read as forward
        parts.append(f"{size}{'faster' if faster else 'slower'}{' backward' if v < 0 else ''}")
    dp = omega.pitch - last.pitch
    if abs(dp) >= SAME_PITCH:
        size = "a bit " if abs(dp) < BIG_PITCH else ""
        parts.append(f"head {size}{'higher' if dp > 0 else 'lower'}")
    if omega.gait != last.gait:
        parts.append(f"{GAIT_ING[omega.gait]} instead")
    if parts:
        return ", ".join(parts)
    return "your last result" if omega == last else "almost your last result"


# how sure the result is --------------------------------------------------------------------------
def _level(certainty: float) -> str:
    return "sure" if certainty >= SURE else ("fairly sure" if certainty >= FAIRLY_SURE else "unsure")


def _certainty(u: float | None, component: str) -> float:
    if u is None or not math.isfinite(u):
        return 0.0
    i = COMPONENTS.index(component)
    return float(min(1.0, max(0.0, 1.0 - 2.0 * u / float(UPPER[i] - LOWER[i]))))


def _article(gait: str) -> str:
    return f"a {gait}"


def confidence(omega: Omega, uncertainty: dict, gait_probabilities: dict | None) -> dict:
    """{"items": [{name, value, certainty, level, spread, text}], "summary": one sentence}."""
    deployed = omega.deployed()
    items = []
    v = deployed.velocity
    u = uncertainty.get("velocity")
    c = _certainty(u, "velocity")
    direction = "forward" if v > 0 else "backward"
    spread = "the ranking says little about it" if u is None else f"± {u:.2f} m/s"
    if u is not None and abs(v) >= STANDING and u >= abs(v):
        c = min(c, CROSSES_ZERO)
        spread += f": it may as well stand or go {'backward' if v > 0 else 'forward'}"
    items.append({"name": "speed", "certainty": c, "level": _level(c),
                  "value": "standing still" if abs(v) < STANDING else f"{abs(v):.2f} m/s {direction}",
                  "spread": spread})
    p = deployed.pitch
    u = uncertainty.get("pitch")
    c = _certainty(u, "pitch")
    deg = math.degrees(p)
    items.append({"name": "head angle", "certainty": c, "level": _level(c),
                  "value": "level" if abs(deg) < 1 else f"{abs(deg):.0f}° {'up' if p > 0 else 'down'}",
                  "spread": "the ranking says little about it" if u is None
                  else f"± {math.degrees(u):.0f}°"})
    gait = deployed.gait
    if gait_probabilities:
        prob = float(gait_probabilities.get(gait, 0.0))
        chance = 1.0 / len(GAITS)  # what knowing nothing gives the most probable gait at least
        c = max(0.0, min(1.0, (prob - chance) / (1.0 - chance)))
        spread, belief = _gait_belief_words(gait, gait_probabilities)
    else:
        weights = sorted(((float(w), g) for w, g in zip(omega.gait_weights, GAITS)), reverse=True)
        c = max(0.0, min(1.0, weights[0][0] - weights[1][0]))
        how = "clearly" if c >= SURE else ("fairly clearly" if c >= FAIRLY_SURE else "only slightly")
        spread = f"the ranking favours it {how} over {_article(weights[1][1])}"
        prob = None
    items.append({"name": "gait", "certainty": c, "level": _level(c), "value": GAIT_ING[gait],
                  "probability": prob, "spread": spread})
    for item in items:
        item["text"] = f"{item['level']} about the {item['name']}"
    groups: dict[str, list[str]] = {}
    for item in items:
        groups.setdefault(item["level"], []).append(f"the {item['name']}")
    said = [f"{level} about {_and(groups[level])}" for level in ("sure", "fairly sure", "unsure")
            if level in groups]
    summary = ", ".join(said) + "."
    if gait_probabilities:
        summary += f" {belief}"
    return {"items": items, "summary": summary[0].upper() + summary[1:]}


def _gait_belief_words(gait: str, probabilities: dict) -> tuple[str, str]:
    """(the gait item's spread, the summary's sentence): "80 % likely, else pacing at 15 %",
    "Most likely trotting (80 %), else pacing (15 %)." The runner-up from 10 %."""
    from gaitpref.preference.posterior import _percent  # torch: only when needed

    others = sorted((float(probabilities.get(g, 0.0)), g) for g in GAITS if g != gait)
    p_second, second = others[-1]
    p = float(probabilities.get(gait, 0.0))
    spread, sentence = f"{_percent(p)} likely", f"Most likely {GAIT_ING[gait]} ({_percent(p)})"
    if p_second >= 0.1:
        spread += f", else {GAIT_ING[second]} at {_percent(p_second)}"
        sentence += f", else {GAIT_ING[second]} ({_percent(p_second)})"
    return spread, sentence + "."


def _and(words: Sequence[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


# the JSON ---------------------------------------------------------------------------------------
def relative_json(round_: int, last: Omega) -> dict:
    """What a refine round is built around: round `round_`'s result, as deployed."""
    return {"round": round_, "omega": last.to_list(), "omega_words": describe(last)}


def candidate_fields(cid: str, idx: int, omega: Omega, rationale: str, blind: bool = False,
                     last: Omega | None = None) -> dict:
    """A candidate's fields known before its rollout exists; `last`: the result a refine round
    is built around."""
    again = _SHOWN_AGAIN.match(rationale)
    return {"id": cid, "label": LABELS[idx], "index": idx, "omega": omega.to_list(),
            "omega_words": describe(omega), "rationale": "" if blind else rationale,
            "relation": None if last is None else relation_words(omega, last),
            "again": None if again is None or blind else f"round {again[1]}, ranked {again[2]}"}


def candidate_json(row: dict, blind: bool = False, last: Omega | None = None) -> dict:
    """A stored candidate (the store's record); blind: a user-study set's candidate, without
    the rationale that names its source."""
    return {**candidate_fields(row["id"], row["idx"], row["omega"], row["rationale"], blind, last),
            **rollout_urls(row["rollout"]), "summary": row["summary"]}


def result_fields(round_: int, omega: Omega, deployed: Omega, uncertainty: dict, loss: float,
                  accuracy: float | None, gait_probabilities: dict | None) -> dict:
    """A learned result's fields known before its rollout exists."""
    from gaitpref.app.pipeline import robot_command_json

    return {"round": round_, "omega": omega.to_list(), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed),
            "gait_weights": dict(zip(COMPONENTS[2:], omega.to_list()[2:])),
            "gait_probabilities": gait_probabilities,
            "uncertainty": uncertainty, "confidence": confidence(omega, uncertainty,
                                                                 gait_probabilities),
            "loss": loss, "accuracy": accuracy, "robot": robot_command_json(deployed)}


def result_json(row: dict) -> dict:
    """A stored result (the store's record)."""
    fields = result_fields(row["round"], row["omega"], row["omega_deployed"], row["uncertainty"],
                           row["loss"], row["accuracy"], row["gait_probabilities"])
    return {**fields, **rollout_urls(row["rollout"]), "summary": row["summary"],
            "created": row["created"]}


def behaviour_json(row: dict) -> dict:
    """A saved behaviour (the store's record)."""
    deployed = row["omega_deployed"]
    # No session id: the library is public, and a session id is the key to change it.
    return {"id": row["id"], "name": row["name"], "round": row["round"],
            "description": row["description"],
            "omega": row["omega"].to_list(), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed), "uncertainty": row["uncertainty"],
            **rollout_urls(row["rollout"]), "summary": row["summary"],
            "export_url": f"/api/behaviours/{row['id']}/export", "created": row["created"]}
