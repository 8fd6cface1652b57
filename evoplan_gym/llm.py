"""Chat client for OpenAI-compatible LLM servers, with token accounting and forgiving JSON replies.

EvoPlan asks a language model to propose plans, and that model usually runs locally behind an
OpenAI-compatible endpoint (vLLM, llama.cpp's ``llama-server``, Ollama). This module wraps the
official ``openai`` client so the rest of evoplan-gym sees one small, typed surface:

* configuration from arguments or from ``OPENAI_BASE_URL`` / ``OPENAI_API_KEY`` /
  ``EVOPLAN_LLM_MODEL``; with no base URL nothing is ever contacted (:attr:`LLMConfig.is_configured`
  lets the offline planner skip the LLM altogether);
* a per-attempt timeout and bounded retries (openai's own exponential backoff), with every
  failure surfaced as :class:`LLMRequestError`, so callers never import ``openai``;
* token usage summed over all calls (:attr:`LLMClient.usage`), because benchmark reports quote
  the LLM cost of each planner;
* JSON extraction that never raises on junk text (:func:`parse_json_reply`), because a model's
  malformed answer is a planning outcome to score, not a crash.

Example::

    from evoplan_gym.llm import JSONFailure, LLMClient, LLMConfig

    config = LLMConfig(base_url="http://localhost:8000/v1", model="qwen2.5-7b-instruct")
    with LLMClient(config) as llm:
        result = llm.chat_json("Reply with a JSON object {'plan': [...]}.")
        if isinstance(result, JSONFailure):
            print("unusable reply:", result.reason)
        else:
            print(result.value["plan"])
        print(llm.usage.total_tokens, "tokens so far")
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # imported by LLMClient when it is built: openai alone takes ~0.8 s to load
    import openai

__all__ = [
    "ENV_API_KEY",
    "ENV_BASE_URL",
    "ENV_MODEL",
    "PLACEHOLDER_API_KEY",
    "ChatReply",
    "JSONFailure",
    "JSONReply",
    "JSONResult",
    "LLMClient",
    "LLMConfig",
    "LLMError",
    "LLMNotConfiguredError",
    "LLMRequestError",
    "TokenUsage",
    "parse_json_reply",
]

ENV_BASE_URL = "OPENAI_BASE_URL"
ENV_API_KEY = "OPENAI_API_KEY"
ENV_MODEL = "EVOPLAN_LLM_MODEL"
#: Sent when no key is configured: the openai client insists on one, local servers ignore it.
PLACEHOLDER_API_KEY = "not-needed"


class LLMError(Exception):
    """Base of the errors this module raises, so callers can catch them in one place."""


class LLMNotConfiguredError(LLMError):
    """The client lacks a setting (base URL or model) it needs before it may send a request."""


class LLMRequestError(LLMError):
    """A request failed after its retries: connection error, timeout, HTTP error or bad reply.

    The underlying ``openai`` exception, if any, is chained as ``__cause__``.

    :param message: what failed, and where.
    :param status_code: the HTTP status of the last attempt, or ``None`` when there was no
        HTTP reply (connection error, timeout) or the reply itself was malformed.
    """

    def __init__(self, message: str, *, status_code: int | None = None) -> None:
        super().__init__(message)
        self.status_code = status_code


def _env(name: str) -> str | None:
    """Read an environment variable, treating an empty value as unset."""
    value = os.environ.get(name, "").strip()
    return value or None


@dataclass(frozen=True)
class LLMConfig:
    """Where and how to reach the chat server; fields left ``None`` are read from the environment.

    Explicit arguments win over environment variables, and an empty variable counts as unset,
    so ``LLMConfig()`` means "whatever the shell configured" and the fields always hold the
    effective values (the API key is kept out of ``repr``).

    :param base_url: the server's OpenAI-compatible root, including ``/v1`` (e.g.
        ``http://localhost:8000/v1`` for vLLM or llama.cpp, ``http://localhost:11434/v1`` for
        Ollama); falls back to ``OPENAI_BASE_URL``. Without one, no request is ever made.
    :param model: the model name sent with each request; falls back to ``EVOPLAN_LLM_MODEL``.
        If both are unset the client asks the server's ``/models`` once and uses the first
        model listed (a local server usually serves exactly one).
    :param api_key: the bearer token; falls back to ``OPENAI_API_KEY``, then to
        :data:`PLACEHOLDER_API_KEY`, since local servers need none.
    :param timeout_s: time limit of each attempt in seconds (connect, read and write alike).
    :param max_retries: retries after the first attempt, on connection errors, timeouts and
        HTTP 408/409/429/5xx, with openai's exponential backoff (or the server's Retry-After).
    :param temperature: default sampling temperature; 0 keeps benchmark runs as repeatable as
        the server allows.
    :param max_tokens: default cap on completion tokens; ``None`` leaves it to the server.
    """

    base_url: str | None = None
    model: str | None = None
    api_key: str | None = field(default=None, repr=False)
    timeout_s: float = 60.0
    max_retries: int = 2
    temperature: float = 0.0
    max_tokens: int | None = None

    def __post_init__(self) -> None:
        for name, env_name in (
            ("base_url", ENV_BASE_URL),
            ("model", ENV_MODEL),
            ("api_key", ENV_API_KEY),
        ):
            if getattr(self, name) is None:
                object.__setattr__(self, name, _env(env_name))
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise ValueError(
                f"LLMConfig: timeout_s must be a positive number, got {self.timeout_s}"
            )
        if self.max_retries < 0:
            raise ValueError(f"LLMConfig: max_retries must be >= 0, got {self.max_retries}")
        if self.max_tokens is not None and self.max_tokens < 1:
            raise ValueError(f"LLMConfig: max_tokens must be >= 1 or None, got {self.max_tokens}")

    @property
    def is_configured(self) -> bool:
        """Whether a server URL is set, i.e. whether the LLM may be called at all."""
        return self.base_url is not None


@dataclass(frozen=True)
class TokenUsage:
    """Tokens spent as the server reported them, and how many chat calls they cover.

    A call retried internally counts once; a server that reports no usage adds a request with
    zero tokens, so ``requests`` stays an honest call count.
    """

    prompt_tokens: int = 0
    completion_tokens: int = 0
    total_tokens: int = 0
    requests: int = 0

    def __add__(self, other: TokenUsage) -> TokenUsage:
        """Sum two tallies field by field."""
        if not isinstance(other, TokenUsage):
            return NotImplemented
        return TokenUsage(
            prompt_tokens=self.prompt_tokens + other.prompt_tokens,
            completion_tokens=self.completion_tokens + other.completion_tokens,
            total_tokens=self.total_tokens + other.total_tokens,
            requests=self.requests + other.requests,
        )


@dataclass(frozen=True)
class ChatReply:
    """One answered chat call.

    :param text: the assistant message's content (``""`` if the server sent none).
    :param usage: this call's tokens (``requests == 1``).
    :param model: the model name the server reports having used.
    :param finish_reason: why generation stopped (``"stop"``, ``"length"``, ...), if reported.
    """

    text: str
    usage: TokenUsage
    model: str
    finish_reason: str | None


@dataclass(frozen=True)
class JSONReply:
    """A JSON object or array found in a reply.

    :param value: the decoded object or array.
    :param source: where it was found: the whole reply (``"bare"``), a fenced code block
        (``"fenced"``), or embedded in prose (``"embedded"``).
    :param raw_text: the reply text it was parsed from.
    :param reply: the chat call it came from, when produced by :meth:`LLMClient.chat_json`.
    """

    value: dict[str, Any] | list[Any]
    source: Literal["bare", "fenced", "embedded"]
    raw_text: str
    reply: ChatReply | None = None


@dataclass(frozen=True)
class JSONFailure:
    """A reply with no usable JSON in it; a value, not an exception, so planners can score it.

    :param reason: what was wrong, phrased so it can be fed back to the model.
    :param raw_text: the reply text.
    :param reply: the chat call it came from (its usage still counts), when produced by
        :meth:`LLMClient.chat_json`.
    """

    reason: str
    raw_text: str
    reply: ChatReply | None = None


JSONResult = JSONReply | JSONFailure

# A fenced block: ``` plus an optional language tag on the opening line, up to the next ```.
_FENCED_BLOCK = re.compile(r"```[^\n`]*\n(.*?)```", re.DOTALL)
# Reasoning models (DeepSeek-R1, Qwen3) may open their reply with a <think> block holding drafts.
_LEADING_THINK = re.compile(r"\A\s*<think>.*?</think>", re.DOTALL | re.IGNORECASE)
_OPENING_BRACKET = re.compile(r"[\[{]")
# Each failed start position can cost a scan to the end of the text; past this many failures
# the prose scan stops, so a degenerate reply (a repetition loop of "[1,") stays cheap.
_MAX_FAILED_STARTS = 1000


def _decode_container(text: str) -> dict[str, Any] | list[Any] | str:
    """Decode ``text`` as one JSON object or array; on failure return the reason instead."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        return f"{exc.msg} at line {exc.lineno} column {exc.colno}"
    except RecursionError:
        return "nested too deeply"
    except ValueError as exc:  # e.g. an integer longer than Python's 4300-digit limit
        return str(exc)
    if isinstance(value, dict | list):
        return value
    return f"found a JSON {type(value).__name__}, not an object or array"


def _largest_embedded(text: str) -> dict[str, Any] | list[Any] | None:
    """The longest JSON object or array that starts at a bracket in ``text`` and is not nested.

    The longest rather than the first, so a stray ``[1]`` in the prose does not beat the real
    payload and an array of objects comes back whole rather than as its first element.
    """
    decoder = json.JSONDecoder()
    best: dict[str, Any] | list[Any] | None = None
    best_length = 0
    failures = 0
    match = _OPENING_BRACKET.search(text)
    while match is not None and failures < _MAX_FAILED_STARTS:
        start = match.start()
        try:
            value, end = decoder.raw_decode(text, start)
        except (ValueError, RecursionError):
            failures += 1
            match = _OPENING_BRACKET.search(text, start + 1)
            continue
        if end - start > best_length:
            best, best_length = value, end - start
        match = _OPENING_BRACKET.search(text, end)
    return best


def parse_json_reply(text: str) -> JSONResult:
    """Find the JSON object or array in a model's reply; never raises.

    Tried in order: the whole reply, then each fenced code block (```json or untagged), then
    the longest object or array embedded in the prose. A leading ``<think>...</think>`` block
    is skipped first, so a reasoning model's drafts are not mistaken for its answer.

    :param text: the reply text.
    :returns: a :class:`JSONReply`, or a :class:`JSONFailure` saying what was wrong.
    """
    body = _LEADING_THINK.sub("", text, count=1).strip()
    if not body:
        return JSONFailure(reason="the reply is empty", raw_text=text)
    decoded = _decode_container(body)
    if not isinstance(decoded, str):
        return JSONReply(value=decoded, source="bare", raw_text=text)
    fence_error: str | None = None
    for block in _FENCED_BLOCK.finditer(body):
        decoded = _decode_container(block.group(1).strip())
        if not isinstance(decoded, str):
            return JSONReply(value=decoded, source="fenced", raw_text=text)
        fence_error = fence_error or decoded
    embedded = _largest_embedded(body)
    if embedded is not None:
        return JSONReply(value=embedded, source="embedded", raw_text=text)
    if fence_error is not None:
        return JSONFailure(
            reason=f"the fenced code block is not valid JSON: {fence_error}", raw_text=text
        )
    return JSONFailure(reason="no JSON object or array found in the reply", raw_text=text)


def _reported_tokens(usage: object, name: str) -> int:
    """One token count from a ``usage`` object, 0 where the server left it out or sent junk."""
    value = getattr(usage, name, None)
    return value if isinstance(value, int) and value >= 0 else 0


def _usage_of(completion: object) -> TokenUsage:
    """The usage of one completion; servers that omit ``usage`` (or parts of it) count zero."""
    usage = getattr(completion, "usage", None)
    prompt = _reported_tokens(usage, "prompt_tokens")
    completion_tokens = _reported_tokens(usage, "completion_tokens")
    total = _reported_tokens(usage, "total_tokens") or prompt + completion_tokens
    return TokenUsage(prompt, completion_tokens, total, requests=1)


class LLMClient:
    """A chat client for one OpenAI-compatible server, counting the tokens it spends.

    Safe to share between threads (the ``openai`` client is, and the tally is locked). Close it,
    or use it as a context manager, to release its connection pool.

    :param config: where and how to connect; ``None`` reads everything from the environment.
    """

    def __init__(self, config: LLMConfig | None = None) -> None:
        self.config = config if config is not None else LLMConfig()
        self._usage = TokenUsage()
        self._usage_lock = threading.Lock()
        self._model = self.config.model
        self._model_lock = threading.Lock()
        self._client: openai.OpenAI | None = None
        if self.config.base_url is not None:
            import openai

            self._client = openai.OpenAI(
                base_url=self.config.base_url,
                api_key=self.config.api_key or PLACEHOLDER_API_KEY,
                timeout=self.config.timeout_s,
                max_retries=self.config.max_retries,
            )

    @property
    def is_configured(self) -> bool:
        """Whether a server URL is set, i.e. whether :meth:`chat` may be called."""
        return self._client is not None

    @property
    def usage(self) -> TokenUsage:
        """Tokens spent by all answered calls of this client so far."""
        with self._usage_lock:
            return self._usage

    def chat(
        self,
        messages: str | Sequence[Mapping[str, Any]],
        *,
        model: str | None = None,
        temperature: float | None = None,
        max_tokens: int | None = None,
        **extra: Any,
    ) -> ChatReply:
        """Send one chat completion request and return the first choice.

        :param messages: OpenAI-style messages (``{"role": ..., "content": ...}``), or a plain
            string as shorthand for a single user message.
        :param model: overrides the configured model for this call.
        :param temperature: overrides :attr:`LLMConfig.temperature` for this call.
        :param max_tokens: overrides :attr:`LLMConfig.max_tokens` for this call.
        :param extra: further ``chat.completions.create`` arguments (``stop``, ``seed``,
            ``response_format``, ``extra_body`` for server-specific options, ...).
        :raises LLMNotConfiguredError: no base URL is set, or no model is set and the server
            lists none.
        :raises LLMRequestError: the request failed after its retries, or the reply was malformed.
        """
        client = self._require_client()
        if isinstance(messages, str):
            messages = [{"role": "user", "content": messages}]
        params: dict[str, Any] = {
            "model": model if model is not None else self._resolve_model(client),
            "messages": [dict(message) for message in messages],
            "temperature": temperature if temperature is not None else self.config.temperature,
        }
        max_tokens = max_tokens if max_tokens is not None else self.config.max_tokens
        if max_tokens is not None:
            params["max_tokens"] = max_tokens
        import openai  # loaded already: a client exists

        try:
            completion = client.chat.completions.create(**params, **extra)
        except (openai.OpenAIError, json.JSONDecodeError) as exc:
            raise self._request_error("chat completion", exc) from exc
        choices = getattr(completion, "choices", None)
        if not isinstance(choices, list) or not choices:
            raise LLMRequestError(
                f"chat completion from {self.config.base_url} is malformed: it has no choices"
            )
        choice = choices[0]
        content = getattr(getattr(choice, "message", None), "content", None)
        usage = _usage_of(completion)
        with self._usage_lock:
            self._usage += usage
        reported_model = getattr(completion, "model", None)
        return ChatReply(
            text=content if isinstance(content, str) else "",
            usage=usage,
            model=reported_model if isinstance(reported_model, str) else params["model"],
            finish_reason=getattr(choice, "finish_reason", None),
        )

    def chat_json(
        self,
        messages: str | Sequence[Mapping[str, Any]],
        *,
        model: str | None = None,
        temperature: float | None = None,
        max_tokens: int | None = None,
        **extra: Any,
    ) -> JSONResult:
        """Like :meth:`chat`, then parse the reply with :func:`parse_json_reply`.

        Junk text comes back as a :class:`JSONFailure` (with the :class:`ChatReply` attached,
        so its usage is not lost); request failures still raise. To make the server itself
        constrain the output, pass e.g. ``response_format={"type": "json_object"}``.

        :param messages: as for :meth:`chat`.
        :param model: as for :meth:`chat`.
        :param temperature: as for :meth:`chat`.
        :param max_tokens: as for :meth:`chat`.
        :param extra: as for :meth:`chat`.
        :raises LLMNotConfiguredError: as for :meth:`chat`.
        :raises LLMRequestError: as for :meth:`chat`.
        """
        reply = self.chat(
            messages, model=model, temperature=temperature, max_tokens=max_tokens, **extra
        )
        return dataclasses.replace(parse_json_reply(reply.text), reply=reply)

    def close(self) -> None:
        """Release the HTTP connection pool."""
        if self._client is not None:
            self._client.close()

    def __enter__(self) -> LLMClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _require_client(self) -> openai.OpenAI:
        """The ``openai`` client, or a clear error when no server is configured."""
        if self._client is None:
            raise LLMNotConfiguredError(
                "no LLM server configured: pass LLMConfig(base_url='http://host:port/v1') or set "
                f"the {ENV_BASE_URL} environment variable (e.g. http://localhost:8000/v1 for vLLM, "
                "http://localhost:11434/v1 for Ollama)"
            )
        return self._client

    def _resolve_model(self, client: openai.OpenAI) -> str:
        """The configured model, else the first one the server lists (asked once, then kept)."""
        import openai  # loaded already: a client exists

        with self._model_lock:
            if self._model is None:
                try:
                    listed = [entry.id for entry in client.models.list().data]
                except (openai.OpenAIError, json.JSONDecodeError) as exc:
                    raise self._request_error("listing models", exc) from exc
                if not listed:
                    raise LLMNotConfiguredError(
                        f"no model configured and the server at {self.config.base_url} lists "
                        f"none: pass LLMConfig(model=...) or set {ENV_MODEL}"
                    )
                self._model = listed[0]
            return self._model

    def _request_error(
        self, what: str, exc: openai.OpenAIError | json.JSONDecodeError
    ) -> LLMRequestError:
        """Translate a failure into our own error, naming the server and the attempts.

        A ``JSONDecodeError`` means a 200 reply that is not JSON at all, typically a web page
        served because ``base_url`` lacks the ``/v1`` suffix.
        """
        import openai  # loaded already: a client exists

        where = self.config.base_url
        retries = self.config.max_retries
        if isinstance(exc, json.JSONDecodeError):
            message = (
                f"{what} from {where} is not JSON ({exc.msg}); "
                "is base_url the server's OpenAI-compatible root, usually ending in /v1?"
            )
        elif isinstance(exc, openai.APITimeoutError):
            message = (
                f"{what} to {where} timed out after {self.config.timeout_s} s "
                f"(with up to {retries} retries)"
            )
        elif isinstance(exc, openai.APIConnectionError):
            message = f"{what}: could not connect to {where} (with up to {retries} retries): {exc}"
        elif isinstance(exc, openai.APIStatusError):
            message = f"{what} to {where} failed with HTTP {exc.status_code}: {exc.message}"
            return LLMRequestError(message, status_code=exc.status_code)
        else:
            message = f"{what} to {where} failed: {exc}"
        return LLMRequestError(message)
