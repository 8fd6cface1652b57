"""The local OpenAI-compatible server fixture (``server``) for this folder's LLM tests."""

from tests.helpers.llm_server import server

__all__ = ["server"]
