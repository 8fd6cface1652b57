"""A real OpenAI-compatible chat server on the loopback address, replaying fixed replies.

A test folder that needs it imports the fixture into its ``conftest.py``:
``from tests.helpers.llm_server import server``.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest


class Replay:
    """Replies served in order: (status, text, delay_s); usage derived from the lengths."""

    def __init__(self, replies: list[tuple[int, str, float]]) -> None:
        self.replies = list(replies)
        self.prompts: list[str] = []
        self.usage_sent = 0
        self.lock = threading.Lock()

    def next(self, prompt: str) -> tuple[int, str, float, dict[str, int]]:
        with self.lock:
            self.prompts.append(prompt)
            status, text, delay = self.replies.pop(0) if self.replies else (200, "no idea", 0.0)
            usage = {"prompt_tokens": len(prompt) // 4, "completion_tokens": len(text) // 4 + 1}
            usage["total_tokens"] = usage["prompt_tokens"] + usage["completion_tokens"]
            if status == 200 and delay == 0:
                self.usage_sent += usage["total_tokens"]
            return status, text, delay, usage


@pytest.fixture
def server() -> Iterator[tuple[str, Replay]]:
    replay = Replay([])

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

        def do_POST(self) -> None:
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            status, text, delay, usage = replay.next(body["messages"][-1]["content"])
            time.sleep(delay)
            if status != 200:
                payload = {"error": {"message": "server overloaded", "type": "server_error"}}
            else:
                payload = {
                    "id": "chatcmpl-1",
                    "object": "chat.completion",
                    "created": 0,
                    "model": body["model"],
                    "choices": [
                        {
                            "index": 0,
                            "message": {"role": "assistant", "content": text},
                            "finish_reason": "stop",
                        }
                    ],
                    "usage": usage,
                }
            data = json.dumps(payload).encode()
            try:
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up (timeout)

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/v1", replay
    httpd.shutdown()
    httpd.server_close()
