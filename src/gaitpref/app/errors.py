"""How the app says what went wrong: ApiError (a status and one line), the JSON error body
{"error": "<what is wrong>"}, and the exception handlers that turn every failure (validation,
a rule of the round, an unknown route, the language model) into it: never a 500 for bad
input."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from gaitpref.app.requests import validation_message
from gaitpref.errors import GaitprefError

log = logging.getLogger("gaitpref.app")


class ApiError(Exception):
    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None,
                 extra: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = headers
        self.extra = extra  # more fields of the error body (e.g. a suggested name)


def or_404(record, message: str):
    """`record` (a store read), or a 404 saying `message` if there is none."""
    if record is None:
        raise ApiError(404, message)
    return record


def error_response(status: int, message: str, headers: dict | None = None,
                   extra: dict | None = None) -> JSONResponse:
    # A message may quote input; a lone surrogate in it must not turn the 4xx into a 500.
    message = message.encode("utf-8", "backslashreplace").decode("utf-8")
    return JSONResponse({"error": message, **(extra or {})}, status_code=status, headers=headers)


def error_of(exc: Exception) -> tuple[int, str, dict | None]:
    """(status, one-line message, headers) for an error raised by a handler's work."""
    from gaitpref.language.errors import LLMError

    if isinstance(exc, ApiError):
        return exc.status, exc.message, exc.headers
    if isinstance(exc, LLMError):  # the language model failed, not the request
        log.warning("language backend failed: %s", exc)
        return 502, (f"the language backend failed: {llm_failure(exc)}; the server's log has "
                     "the details"), None
    if isinstance(exc, GaitprefError):
        return 400, str(exc), None
    log.error("internal error", exc_info=exc)
    return 500, f"internal error: {type(exc).__name__}", None


def llm_failure(exc: Exception) -> str:
    """What went wrong with the LLM, in words of the app's own: an upstream message can hold
    the base URL's credentials or the request's headers (some servers echo Authorization), so
    none of its text reaches an HTTP client; the operator finds it in the log."""
    from gaitpref.language import errors

    for kind, words in ((errors.LLMAuthError, "the LLM server rejected the API key"),
                        (errors.LLMTimeoutError, "the LLM server did not answer in time"),
                        (errors.LLMConnectionError, "the LLM server could not be reached"),
                        (errors.LLMRefusalError, "the model declined to answer"),
                        (errors.LLMResponseError, "the model gave no usable answer")):
        if isinstance(exc, kind):
            return words
    return "the LLM server refused or failed the request"


def _body_problem(exc: Exception) -> str:
    """FastAPI answers 400 "There was an error parsing the body" for any failure reading or
    decoding the body (fastapi/routing.py, get_request_handler); say which."""
    cause = exc.__cause__
    if isinstance(cause, RecursionError):
        return "request body is nested too deeply"
    if isinstance(cause, UnicodeDecodeError):
        return "request body is not valid UTF-8 JSON"
    return "the request body could not be read"


def install_error_handlers(app: FastAPI, max_body: int) -> None:
    """Every failure of a request as error_response (max_body: the body limit, for its 413)."""

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return error_response(exc.status, exc.message, exc.headers, exc.extra)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return error_response(400, validation_message(list(exc.errors())))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        message = exc.detail if isinstance(exc.detail, str) else "request failed"
        headers = None
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such resource: {request.url.path}"
        elif exc.status_code == 405:
            message = f"{request.method} is not allowed on {request.url.path}"
        elif exc.status_code == 413:  # FastAPI stopped reading a chunked body at the limit
            message = f"request body is over the limit of {max_body} bytes"
            headers = {"Connection": "close"}  # else uvicorn reads (and drops) the rest of it
        elif exc.status_code == 400 and message == "There was an error parsing the body":
            message = _body_problem(exc)
        return error_response(exc.status_code, message, headers)

    @app.exception_handler(GaitprefError)
    async def _gaitpref(request: Request, exc: GaitprefError):
        status, message, _ = error_of(exc)
        return error_response(status, message)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("internal error on %s", request.url.path)
        return error_response(500, f"internal error: {type(exc).__name__}")
