"""The LLM prompts, after the paper: in-context (description -> omega) examples from the
behaviour library, the meaning and range of each component, a request for candidates that
cover the plausible interpretations, reasoning first, then strict JSON."""

from __future__ import annotations

import json
from typing import Sequence

from gaitpref.language.library import Behaviour
from gaitpref.task.envelope import ENVELOPES
from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS, Omega

Message = dict[str, str]

SYSTEM = f"""You design behaviours for a small quadruped robot dog (Stanford Pupper v3). Its \
walking policy is steered by a task vector with three parts:
- velocity: forward speed in m/s, from {VELOCITY_BOUNDS[0]} (fast backward) to \
{VELOCITY_BOUNDS[1]} (fast forward); 0 means stepping in place. Useful values: -0.5, -0.25, 0, \
0.25, 0.5 (anything in between is allowed).
- pitch: body pitch in radians, from {PITCH_BOUNDS[0]} (nose down, head low) to \
{PITCH_BOUNDS[1]} (nose up, head high); 0 is level. Useful values: -0.3, -0.15, 0, 0.15, 0.3.
- gait: one of "trot" (diagonal legs move together: the ordinary, efficient gait), "pace" \
(both legs on one side move together: an ambling, rolling, lazy-looking gait) or "bound" \
(front legs together, then back legs: a bouncy, leaping, energetic gait).
A bound holds only {ENVELOPES['bound'].describe()}: a faster or steeper behaviour needs a trot or a pace.
You answer with reasoning and JSON only; you never write code."""

CANDIDATE_FORM = ('{"reasoning": "<your step-by-step reasoning>", "candidates": '
                  '[{"velocity": <number>, "pitch": <number>, "gait": "trot" | "pace" | "bound", '
                  '"why": "<a few words>"}, ...]}')
RANKING_FORM = '{"reasoning": "<your step-by-step reasoning>", "ranking": [<ids, best first>]}'


def vector_json(omega: Omega) -> str:
    return json.dumps({"velocity": round(omega.velocity, 3), "pitch": round(omega.pitch, 3),
                       "gait": omega.gait})


def examples_block(examples: Sequence[Behaviour]) -> str:
    if not examples:
        return ""
    lines = ["Examples of descriptions and their task vectors:"]
    for b in examples:
        lines.append(f"- {json.dumps(b.description)} -> {vector_json(b.omega)}  ({b.rationale})")
    return "\n".join(lines) + "\n\n"


def _answer_rules(form: str) -> str:
    return ("First think step by step about what the description implies for speed, direction, "
            "head position and gait. Then give your answer as one JSON object, with nothing "
            f"after it, exactly in this form:\n{form}")


def propose_messages(description: str, n: int, examples: Sequence[Behaviour]) -> list[Message]:
    ask = (f"{examples_block(examples)}New description: {json.dumps(description)}\n\n"
           f"Propose exactly {n} different candidate task vectors for this description that "
           "together cover its plausible interpretations (the different speeds, directions, "
           "head positions and gaits a person might mean), the most likely first. No two "
           "candidates may be the same. Velocity must stay within [-0.5, 0.5] and pitch within "
           f"[-0.3, 0.3].\n\n{_answer_rules(CANDIDATE_FORM)}")
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": ask}]


def best_guess_messages(description: str, examples: Sequence[Behaviour]) -> list[Message]:
    ask = (f"{examples_block(examples)}New description: {json.dumps(description)}\n\n"
           "Give the single task vector that best matches this description: a list of exactly "
           "one candidate. Velocity must stay within [-0.5, 0.5] and pitch within [-0.3, 0.3]."
           f"\n\n{_answer_rules(CANDIDATE_FORM)}")
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": ask}]


def revise_messages(description: str, current: Omega, feedback: str,
                    examples: Sequence[Behaviour]) -> list[Message]:
    ask = (f"{examples_block(examples)}The user asked for: {json.dumps(description)}\n"
           f"The robot now runs: {vector_json(current)}\n"
           f"After watching it, the user said: {json.dumps(feedback)}\n\n"
           "Give one revised task vector that changes what the user asked to change and keeps "
           "the rest: a list of exactly one candidate. Velocity must stay within [-0.5, 0.5] "
           f"and pitch within [-0.3, 0.3].\n\n{_answer_rules(CANDIDATE_FORM)}")
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": ask}]


def rank_messages(description: str, figures: Sequence[dict]) -> list[Message]:
    rows = "\n".join(f"- id {i}: {json.dumps(f)}" for i, f in enumerate(figures))
    ask = (f"The user asked for: {json.dumps(description)}\n"
           f"The robot was run with {len(figures)} candidate task vectors. What each rollout "
           "measurably did: mean_velocity (m/s, + = forward), mean_pitch (rad, + = nose up), "
           f"gait_match (how well the foot contacts agree with each of {', '.join(GAITS)}, "
           "0 to 1; the highest is the gait it actually used), fell (it fell over), and the "
           f"commanded vector:\n{rows}\n\n"
           "Rank all rollouts from the best to the worst match for the description; each id "
           "exactly once.\n\n"
           "First think step by step about what the description implies and how each rollout "
           "compares. Then give your answer as one JSON object, with nothing after it, exactly "
           f"in this form:\n{RANKING_FORM}")
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": ask}]


def reask_message(error: str) -> Message:
    return {"role": "user", "content": (
        f"Your answer could not be used: {error}. Answer again with a corrected JSON object "
        "in the form requested, with nothing after it.")}
