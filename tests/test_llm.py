"""Tests of evoplan_gym.llm: the real openai client against a scripted local HTTP server."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.llm import (
    ENV_API_KEY,
    ENV_BASE_URL,
    ENV_MODEL,
    PLACEHOLDER_API_KEY,
    ChatReply,
    JSONFailure,
    JSONReply,
    LLMClient,
    LLMConfig,
    LLMNotConfiguredError,
    LLMRequestError,
    TokenUsage,
    parse_json_reply,
)

MODEL = "test-model"


def completion(
    content: str | None = "ok",
    *,
    usage: dict[str, int] | None = None,
    model: str = MODEL,
    finish_reason: str = "stop",
) -> dict[str, Any]:
    """A chat.completion body as vLLM / llama.cpp / Ollama send it."""
    body: dict[str, Any] = {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": 1_700_000_000,
        "model": model,
        "choices": [
            {
                "index": 0,
                "message": {"role": "assistant", "content": content},
                "finish_reason": finish_reason,
            }
        ],
    }
    if usage is not None:
        body["usage"] = usage
    return body


def usage(prompt: int, completion_tokens: int) -> dict[str, int]:
    return {
        "prompt_tokens": prompt,
        "completion_tokens": completion_tokens,
        "total_tokens": prompt + completion_tokens,
    }


@dataclass
class Scripted:
    """One scripted response: status, body (JSON-encoded unless str), delay, extra headers."""

    body: dict[str, Any] | str
    status: int = 200
    delay_s: float = 0.0
    headers: dict[str, str] = field(default_factory=dict)


def ok(content: str | None = "ok", **kwargs: Any) -> Scripted:
    return Scripted(completion(content, **kwargs))


def server_error(status: int = 500) -> Scripted:
    # retry-after-ms makes openai retry after 1 ms instead of its 0.5 s+ backoff.
    return Scripted(
        {"error": {"message": f"scripted {status}"}}, status=status, headers={"retry-after-ms": "1"}
    )


@dataclass
class Received:
    method: str
    path: str
    headers: dict[str, str]
    body: Any


class ScriptedServer:
    """An OpenAI-compatible server on 127.0.0.1 that answers from a queue of scripted responses.

    Responses are served in arrival order whatever the path; with the queue empty it answers
    400 (which openai does not retry), so a test that sends more requests than it scripted fails.
    """

    def __init__(self) -> None:
        self.queue: deque[Scripted] = deque()
        self.received: list[Received] = []
        self.stopping = threading.Event()
        lock = threading.Lock()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:
                pass

            def _serve(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length) if length else b""
                with lock:
                    outer.received.append(
                        Received(
                            self.command,
                            self.path,
                            {k.lower(): v for k, v in self.headers.items()},
                            json.loads(raw) if raw else None,
                        )
                    )
                    scripted = outer.queue.popleft() if outer.queue else None
                if scripted is None:
                    scripted = Scripted(
                        {"error": {"message": "test server: no scripted response left"}}, 400
                    )
                if scripted.delay_s and outer.stopping.wait(scripted.delay_s):
                    return
                payload = (
                    scripted.body if isinstance(scripted.body, str) else json.dumps(scripted.body)
                ).encode()
                try:
                    self.send_response(scripted.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    for name, value in scripted.headers.items():
                        self.send_header(name, value)
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test)

            do_GET = _serve
            do_POST = _serve

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        # A short poll interval keeps shutdown() (hence fixture teardown) from taking 0.5 s.
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True
        )

    def enqueue(self, *responses: Scripted) -> None:
        self.queue.extend(responses)

    def config(self, **kwargs: Any) -> LLMConfig:
        kwargs.setdefault("model", MODEL)
        kwargs.setdefault("max_retries", 0)
        kwargs.setdefault("timeout_s", 5.0)
        return LLMConfig(base_url=self.url, **kwargs)

    def client(self, **kwargs: Any) -> LLMClient:
        return LLMClient(self.config(**kwargs))


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the shell's LLM settings and proxies out of the tests."""
    for name in (ENV_BASE_URL, ENV_API_KEY, ENV_MODEL):
        monkeypatch.delenv(name, raising=False)
    for name in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
        monkeypatch.delenv(name.lower(), raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    scripted = ScriptedServer()
    scripted.thread.start()
    yield scripted
    scripted.stopping.set()
    scripted.httpd.shutdown()
    scripted.httpd.server_close()
    scripted.thread.join(timeout=5)


# --- chat ------------------------------------------------------------------------------------


def test_plain_reply_and_request_body(server: ScriptedServer) -> None:
    server.enqueue(ok("Move to the red block.", usage=usage(12, 5)))
    messages = [
        {"role": "system", "content": "You are a planner."},
        {"role": "user", "content": "Next step?"},
    ]
    with server.client(temperature=0.3, max_tokens=64) as llm:
        reply = llm.chat(messages)

    assert reply == ChatReply(
        text="Move to the red block.",
        usage=TokenUsage(prompt_tokens=12, completion_tokens=5, total_tokens=17, requests=1),
        model=MODEL,
        finish_reason="stop",
    )
    [request] = server.received
    assert (request.method, request.path) == ("POST", "/v1/chat/completions")
    assert request.body["model"] == MODEL
    assert request.body["messages"] == messages
    assert request.body["temperature"] == 0.3
    assert request.body["max_tokens"] == 64
    assert request.headers["authorization"] == f"Bearer {PLACEHOLDER_API_KEY}"


def test_per_call_overrides_and_string_shorthand(server: ScriptedServer) -> None:
    server.enqueue(ok("fine"))
    llm = server.client()
    reply = llm.chat("hello", model="other-model", temperature=0.9, max_tokens=7, seed=3)

    assert reply.text == "fine"
    body = server.received[0].body
    assert body["messages"] == [{"role": "user", "content": "hello"}]
    assert body["model"] == "other-model"
    assert body["temperature"] == 0.9
    assert body["max_tokens"] == 7
    assert body["seed"] == 3


def test_defaults_send_temperature_zero_and_no_max_tokens(server: ScriptedServer) -> None:
    server.enqueue(ok())
    server.client().chat("hi")
    body = server.received[0].body
    assert body["temperature"] == 0.0
    assert "max_tokens" not in body


def test_usage_accumulates_over_calls(server: ScriptedServer) -> None:
    server.enqueue(ok("a", usage=usage(10, 3)), ok("b", usage=usage(20, 4)))
    llm = server.client()
    first = llm.chat("one")
    second = llm.chat("two")

    assert first.usage == TokenUsage(10, 3, 13, 1)
    assert second.usage == TokenUsage(20, 4, 24, 1)
    assert llm.usage == TokenUsage(
        prompt_tokens=30, completion_tokens=7, total_tokens=37, requests=2
    )


def test_missing_usage_counts_the_request_with_zero_tokens(server: ScriptedServer) -> None:
    server.enqueue(ok("no usage here"), ok("partial", usage={"prompt_tokens": 4}))
    llm = server.client()
    reply = llm.chat("hi")
    partial = llm.chat("hi again")

    assert reply.text == "no usage here"
    assert reply.usage == TokenUsage(0, 0, 0, requests=1)
    assert partial.usage == TokenUsage(4, 0, 4, requests=1)
    assert llm.usage == TokenUsage(4, 0, 4, requests=2)


def test_null_content_is_empty_text(server: ScriptedServer) -> None:
    server.enqueue(ok(None, finish_reason="length"))
    reply = server.client().chat("hi")
    assert reply.text == ""
    assert reply.finish_reason == "length"


# --- retries, errors, timeouts ---------------------------------------------------------------


@pytest.mark.parametrize("status", [500, 503, 429, 408])
def test_retryable_error_then_success(server: ScriptedServer, status: int) -> None:
    server.enqueue(server_error(status), ok("recovered", usage=usage(1, 1)))
    llm = server.client(max_retries=2)
    reply = llm.chat("hi")

    assert reply.text == "recovered"
    assert len(server.received) == 2
    assert server.received[0].body == server.received[1].body
    assert llm.usage.requests == 1


def test_persistent_500_raises_after_bounded_retries(server: ScriptedServer) -> None:
    server.enqueue(*[server_error(500) for _ in range(5)])
    llm = server.client(max_retries=1)
    with pytest.raises(LLMRequestError) as caught:
        llm.chat("hi")

    assert len(server.received) == 2
    assert caught.value.status_code == 500
    assert "500" in str(caught.value)
    assert caught.value.__cause__ is not None
    assert llm.usage == TokenUsage()


def test_client_error_is_not_retried(server: ScriptedServer) -> None:
    server.enqueue(Scripted({"error": {"message": "context too long"}}, status=400))
    with pytest.raises(LLMRequestError, match="context too long") as caught:
        server.client(max_retries=3).chat("hi")
    assert caught.value.status_code == 400
    assert len(server.received) == 1


def test_timeout_raises_quickly(server: ScriptedServer) -> None:
    server.enqueue(Scripted(completion("late"), delay_s=3.0))
    llm = server.client(timeout_s=0.2, max_retries=0)
    start = time.monotonic()
    with pytest.raises(LLMRequestError, match="timed out") as caught:
        llm.chat("hi")

    assert time.monotonic() - start < 1.5
    assert caught.value.status_code is None
    assert len(server.received) == 1


def test_connection_refused_raises_request_error() -> None:
    with socket.socket() as sock:  # grab a free port, then leave it closed
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    llm = LLMClient(LLMConfig(base_url=f"http://127.0.0.1:{port}/v1", model=MODEL, max_retries=0))
    with pytest.raises(LLMRequestError, match="could not connect") as caught:
        llm.chat("hi")
    assert caught.value.status_code is None


@pytest.mark.parametrize(
    "body", ['{"id": "x", "object": "chat.completion", "choices": []}', '{"unexpected": true}']
)
def test_reply_without_choices_raises_request_error(server: ScriptedServer, body: str) -> None:
    server.enqueue(Scripted(body))
    with pytest.raises(LLMRequestError, match="no choices"):
        server.client().chat("hi")


@pytest.mark.parametrize("body", ["<html>Open WebUI</html>", ""])
def test_reply_that_is_not_json_raises_request_error(server: ScriptedServer, body: str) -> None:
    server.enqueue(Scripted(body))
    with pytest.raises(LLMRequestError, match="not JSON") as caught:
        server.client().chat("hi")
    assert "/v1" in str(caught.value)


# --- configuration ---------------------------------------------------------------------------


def test_not_configured_makes_no_request_and_explains() -> None:
    config = LLMConfig()
    assert config.base_url is None
    assert not config.is_configured
    llm = LLMClient(config)
    assert not llm.is_configured
    with pytest.raises(LLMNotConfiguredError, match=ENV_BASE_URL) as caught:
        llm.chat("hi")
    assert "base_url" in str(caught.value)
    with pytest.raises(LLMNotConfiguredError):
        llm.chat_json("hi")


def test_environment_configuration(server: ScriptedServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENV_BASE_URL, server.url)
    monkeypatch.setenv(ENV_API_KEY, "sk-from-env")
    monkeypatch.setenv(ENV_MODEL, "env-model")
    server.enqueue(ok("from env"))
    config = LLMConfig(max_retries=0)
    assert config.is_configured
    assert (config.base_url, config.model, config.api_key) == (
        server.url,
        "env-model",
        "sk-from-env",
    )
    assert "sk-from-env" not in repr(config)

    with LLMClient() as llm:
        assert llm.chat("hi").text == "from env"
    [request] = server.received
    assert request.body["model"] == "env-model"
    assert request.headers["authorization"] == "Bearer sk-from-env"


def test_explicit_values_win_over_environment(
    server: ScriptedServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(ENV_BASE_URL, "http://127.0.0.1:9/v1")  # nothing listens there
    monkeypatch.setenv(ENV_API_KEY, "sk-from-env")
    monkeypatch.setenv(ENV_MODEL, "env-model")
    server.enqueue(ok())
    llm = LLMClient(LLMConfig(base_url=server.url, model="explicit", api_key="sk-explicit"))
    llm.chat("hi")
    [request] = server.received
    assert request.body["model"] == "explicit"
    assert request.headers["authorization"] == "Bearer sk-explicit"


def test_empty_environment_variable_counts_as_unset(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENV_BASE_URL, "  ")
    assert not LLMConfig().is_configured


@pytest.mark.parametrize(
    "kwargs",
    [{"timeout_s": 0}, {"timeout_s": float("inf")}, {"max_retries": -1}, {"max_tokens": 0}],
)
def test_invalid_config_values_are_rejected(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        LLMConfig(base_url="http://127.0.0.1:1/v1", **kwargs)


def test_model_discovered_from_server_once(server: ScriptedServer) -> None:
    models = {
        "object": "list",
        "data": [
            {"id": "served-model", "object": "model", "created": 0, "owned_by": "vllm"},
            {"id": "second-model", "object": "model", "created": 0, "owned_by": "vllm"},
        ],
    }
    server.enqueue(Scripted(models), ok("one"), ok("two"))
    llm = server.client(model=None)
    llm.chat("hi")
    llm.chat("again")

    assert [(r.method, r.path) for r in server.received] == [
        ("GET", "/v1/models"),
        ("POST", "/v1/chat/completions"),
        ("POST", "/v1/chat/completions"),
    ]
    assert server.received[1].body["model"] == "served-model"
    assert server.received[2].body["model"] == "served-model"


def test_no_model_and_empty_model_list_explains(server: ScriptedServer) -> None:
    server.enqueue(Scripted({"object": "list", "data": []}))
    with pytest.raises(LLMNotConfiguredError, match=ENV_MODEL):
        server.client(model=None).chat("hi")
    assert [r.path for r in server.received] == ["/v1/models"]


# --- chat_json -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "source"),
    [
        ('Here is the plan:\n```json\n{"plan": ["pick", "place"]}\n```\nGood luck!', "fenced"),
        ('{"plan": ["pick", "place"]}', "bare"),
        ('Sure! The plan is {"plan": ["pick", "place"]} as requested.', "embedded"),
        ('<think>maybe {"plan": []}?</think>\n{"plan": ["pick", "place"]}', "bare"),
    ],
)
def test_chat_json_extracts_the_object(server: ScriptedServer, content: str, source: str) -> None:
    server.enqueue(ok(content, usage=usage(8, 9)))
    llm = server.client()
    result = llm.chat_json("plan please")

    assert isinstance(result, JSONReply)
    assert result.value == {"plan": ["pick", "place"]}
    assert result.source == source
    assert result.raw_text == content
    assert result.reply is not None and result.reply.usage == TokenUsage(8, 9, 17, 1)
    assert llm.usage.total_tokens == 17


def test_chat_json_on_junk_returns_failure_and_keeps_usage(server: ScriptedServer) -> None:
    server.enqueue(ok("I cannot help with {that} [sorry]", usage=usage(5, 6)))
    llm = server.client()
    result = llm.chat_json("plan please")

    assert isinstance(result, JSONFailure)
    assert result.raw_text == "I cannot help with {that} [sorry]"
    assert "no JSON" in result.reason
    assert result.reply is not None and result.reply.text == result.raw_text
    assert llm.usage == TokenUsage(5, 6, 11, 1)


def test_chat_json_still_raises_on_http_errors(server: ScriptedServer) -> None:
    server.enqueue(server_error(502))
    with pytest.raises(LLMRequestError):
        server.client().chat_json("hi")


# --- parse_json_reply ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[1, 2, 3]", [1, 2, 3]),
        ("```\n[1, 2]\n```", [1, 2]),
        ('See note [1]. Answer: {"a": {"b": [1, 2]}}', {"a": {"b": [1, 2]}}),
        ('Steps: [{"a": 1}, {"b": 2}] done', [{"a": 1}, {"b": 2}]),
        ('```json\nnot json\n```\nbut here: {"ok": true}', {"ok": True}),
        ('{"s": "braces } and ] in strings"} trailing', {"s": "braces } and ] in strings"}),
    ],
)
def test_parse_json_reply_finds_the_payload(text: str, expected: Any) -> None:
    result = parse_json_reply(text)
    assert isinstance(result, JSONReply)
    assert result.value == expected


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty"),
        ("   \n", "empty"),
        ("no json at all", "no JSON object or array"),
        ("42", "no JSON object or array"),
        ('"just a string"', "no JSON object or array"),
        ('```json\n{"a": 1,,}\n```', "fenced code block is not valid JSON"),
        ("[" * 100_000, "no JSON object or array"),
        ('{"a": ' * 50_000, "no JSON object or array"),
        ("```json\n[" + "9" * 5000 + "]\n```", "digits"),
    ],
    ids=[
        "empty",
        "blank",
        "prose",
        "number",
        "string",
        "bad-fence",
        "deep-list",
        "deep-object",
        "huge-int",
    ],
)
def test_parse_json_reply_failures(text: str, reason: str) -> None:
    result = parse_json_reply(text)
    assert isinstance(result, JSONFailure)
    assert reason in result.reason
    assert result.raw_text == text


def test_parse_json_reply_is_fast_on_a_repetition_loop() -> None:
    # ~0.1-0.4 s with the scan's cap of failed starts, ~20 s without it; 5 s leaves room for a
    # loaded 2-core CI machine (1 s failed there at load 14) and still catches a lost cap.
    start = time.monotonic()
    assert isinstance(parse_json_reply("[1," * 50_000), JSONFailure)
    assert time.monotonic() - start < 5.0


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(), children, max_size=4)
    ),
    max_leaves=20,
)
json_containers = st.dictionaries(st.text(), json_values, max_size=5) | st.lists(
    json_values, max_size=5
)
prose = st.text(st.characters(blacklist_characters="{}[]`<"), max_size=40)


@settings(max_examples=300, deadline=None)
@given(st.text() | st.text(alphabet='{}[]":,1a `\n'))
def test_parse_json_reply_never_raises(text: str) -> None:
    result = parse_json_reply(text)
    assert isinstance(result, JSONReply | JSONFailure)
    assert result.raw_text == text


@settings(max_examples=150, deadline=None)
@given(json_containers, st.sampled_from([None, 2]))
def test_parse_json_reply_round_trips_dumped_json(value: Any, indent: int | None) -> None:
    dumped = json.dumps(value, indent=indent)
    result = parse_json_reply(dumped)
    assert isinstance(result, JSONReply)
    assert result.value == value
    assert result.source == "bare"


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.text(), json_values, min_size=1, max_size=5), prose, prose)
def test_parse_json_reply_finds_an_object_wrapped_in_prose(
    value: dict[str, Any], before: str, after: str
) -> None:
    result = parse_json_reply(f"{before}{json.dumps(value)}{after}")
    assert isinstance(result, JSONReply)
    assert result.value == value

    fenced = parse_json_reply(f"{before}\n```json\n{json.dumps(value, indent=2)}\n```\n{after}")
    assert isinstance(fenced, JSONReply)
    assert fenced.value == value
