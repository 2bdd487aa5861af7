"""`gaitpref candidates`: propose candidate omegas for a description.

Kept light at import: the language layer (and onnxruntime or openai) loads inside run()."""

from __future__ import annotations

import argparse

from gaitpref.cli.checks import non_negative_int
from gaitpref.language.config import BACKENDS  # stdlib-only module: still a light import


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("description", help='what the robot should do, e.g. "a scared dog"')
    parser.add_argument("-n", type=int, default=4, help="how many candidates (default 4)")
    parser.add_argument("--backend", choices=BACKENDS, default=None,
                        help="offline prior (default), an OpenAI-compatible LLM, or random")
    parser.add_argument("--base-url", default=None, help="chat-completions server, e.g. "
                        "http://localhost:11434/v1 for Ollama")
    parser.add_argument("--model", default=None, help="LLM model name")
    parser.add_argument("--api-key-env", default=None,
                        help="name of the environment variable holding the API key")
    parser.add_argument("--temperature", type=float, default=None)
    parser.add_argument("--timeout", type=float, default=None, dest="timeout_s",
                        help="seconds the LLM may take in all, retries and re-asks included "
                             "(default 25)")
    parser.add_argument("--max-retries", type=int, default=None,
                        help="re-asks after an invalid answer, and transport retries (default 2)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="sampling seed (default 0)")
    parser.add_argument("--no-cache", action="store_true",
                        help="do not replay or record LLM exchanges")
    parser.add_argument("--config", default=None, help="a gaitpref.toml (default ./gaitpref.toml)")
    parser.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    import json

    from gaitpref.language.config import load_config
    from gaitpref.language.factory import make_generator

    config = load_config(args.config, backend=args.backend, base_url=args.base_url,
                         model=args.model, api_key_env=args.api_key_env,
                         temperature=args.temperature, timeout_s=args.timeout_s,
                         max_retries=args.max_retries, cache=False if args.no_cache else None)
    generator = make_generator(config.backend, config, seed=args.seed)
    proposal = generator.propose_detailed(args.description, args.n, args.seed)
    if args.json:
        print(json.dumps(proposal.to_json(), indent=2))
        return 0
    print(f"{len(proposal.candidates)} candidates for {json.dumps(proposal.description)} "
          f"({proposal.backend}):")
    for i, cand in enumerate(proposal.candidates, 1):
        print(f"  {i}. omega {cand.omega}  ({cand.omega.describe()})")
        if cand.rationale:
            print(f"     {cand.rationale}")
    if proposal.reasoning:
        print("\nreasoning: " + proposal.reasoning)
    return 0
