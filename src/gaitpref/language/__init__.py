"""Candidates from language: the offline prior (behaviour library + sentence embeddings), an
LLM backend for any OpenAI-compatible server, and random candidates, behind one interface.

Import the light names from here; the engines load their heavy libraries on first use."""

from gaitpref.language.base import Candidate, CandidateGenerator, Proposal
from gaitpref.language.config import LanguageConfig, load_config
from gaitpref.language.errors import LanguageError, LLMError
from gaitpref.language.factory import make_generator

__all__ = ["Candidate", "CandidateGenerator", "LanguageConfig", "LanguageError", "LLMError",
           "Proposal", "load_config", "make_generator"]
