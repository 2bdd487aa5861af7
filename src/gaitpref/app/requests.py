"""The JSON bodies the API accepts, as pydantic models (FastAPI validates them before a
handler runs), and the one-line message a failed validation becomes.

Types are strict (no "4" for 4, no 1 for "1"); text goes through the language layer's own
validator, so the app, the study and the CLI accept exactly the same descriptions. Unknown
fields are ignored. Rules that need the database (is this id a candidate of the round?) stay
with the handlers."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, Field, StrictInt, StrictStr
from pydantic_core import PydanticCustomError

from gaitpref.app.store import MAX_NAME
from gaitpref.language.base import check_description, check_feedback, check_text
from gaitpref.language.config import BACKENDS
from gaitpref.language.errors import LanguageError

N_MIN, N_MAX = 2, 9
MAX_PARTICIPANT = 100


def _text(check) -> AfterValidator:
    def run(value: str) -> str:
        try:
            return check(value)
        except LanguageError as exc:  # the message as it is, not pydantic's "Value error, ..."
            raise PydanticCustomError("text", "{message}", {"message": str(exc)}) from None
    return AfterValidator(run)


Description = Annotated[StrictStr, _text(check_description)]
Feedback = Annotated[StrictStr, _text(check_feedback)]
Name = Annotated[StrictStr, _text(lambda v: check_text(v, "name", MAX_NAME))]
Participant = Annotated[StrictStr, _text(lambda v: check_text(v, "participant", MAX_PARTICIPANT))]
# a session's key, compared byte by byte: a lone surrogate cannot be encoded, so the text
# check refuses it as a 400
SessionKey = Annotated[StrictStr, _text(lambda v: check_text(v, "session_id", 200))]
# A group of tied candidate ids; a bare id is a group of one.
Group = Annotated[list[StrictStr], BeforeValidator(lambda v: [v] if isinstance(v, str) else v),
                  Field(min_length=1)]


class SessionRequest(BaseModel):
    description: Description
    n: Annotated[StrictInt, Field(ge=N_MIN, le=N_MAX)] | None = None
    backend: Literal[BACKENDS] | None = None  # type: ignore[valid-type]


class RankingRequest(BaseModel):
    order: Annotated[list[Group], Field(min_length=1)]  # best first


class EmptyRequest(BaseModel):
    """POSTs that take no fields still send a JSON object (see guard: JSON only)."""


class BehaviourRequest(BaseModel):
    name: Name
    session_id: SessionKey


class RenameRequest(BaseModel):
    name: Name
    session_id: SessionKey  # the key: the session the behaviour was saved from


class DeleteRequest(BaseModel):
    session_id: SessionKey


class TrialRequest(BaseModel):
    participant: Participant = "anonymous"
    description: Description


class FeedbackRequest(BaseModel):
    text: Feedback


class RatingsRequest(BaseModel):
    ratings: dict[StrictStr, Annotated[StrictInt, Field(ge=1, le=7)]]
    best: StrictStr


def _where(loc: tuple) -> str:
    out = ""
    for part in loc:
        if part == "body":
            continue
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _got(value: Any) -> str:
    if value is None or isinstance(value, (bool, int, float)):
        return repr(value)
    if isinstance(value, str):
        return repr(value) if len(value) <= 40 else f"a string of {len(value)} characters"
    return f"a {_JSON_NAMES.get(type(value), type(value).__name__)}"


_JSON_NAMES = {dict: "JSON object", list: "JSON array", str: "string"}


_OBJECT = "{where} must be a JSON object, got {got}"
_INTEGER = "{where} must be an integer, got {got}"
_MESSAGES = {  # pydantic's error types (pydantic_core's ErrorType) -> our words
    "missing": "{where} is missing",
    "string_type": "{where} must be a string, got {got}",
    "int_type": _INTEGER, "int_parsing": _INTEGER, "int_from_float": _INTEGER,
    "greater_than_equal": "{where} must be at least {ge}, got {got}",
    "less_than_equal": "{where} must be at most {le}, got {got}",
    "list_type": "{where} must be a list, got {got}",
    "dict_type": _OBJECT, "model_type": _OBJECT, "model_attributes_type": _OBJECT,
    "too_short": "{where} needs at least {min_length} items",
    "literal_error": "{where} must be one of {expected}, got {got}",
}


def validation_message(errors: list[dict]) -> str:
    """The first problem of a failed validation, in one line that names the field."""
    if not errors:
        return "invalid request"
    e = errors[0]
    kind, ctx, where = e.get("type", ""), e.get("ctx") or {}, _where(tuple(e.get("loc", ())))
    got = _got(e.get("input"))
    if kind == "json_invalid":
        return f"request body is not valid JSON: {ctx.get('error', 'cannot parse it')}"
    if not where:  # the body itself
        if kind == "missing":
            return "request body is empty; expected a JSON object"
        return f"request body must be a JSON object, got {got}"
    if kind == "text":
        return str(e.get("msg"))
    if kind == "too_short" and ctx.get("min_length") == 1:
        return f"{where} is empty"
    template = _MESSAGES.get(kind)
    if template is not None:
        return template.format(**{**ctx, "where": where, "got": got})
    return f"{where}: {e.get('msg')}"

