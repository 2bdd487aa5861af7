"""The web app (`gaitpref serve`): routes (server), the service behind them (service), the
compute queue and streaming (compute), errors (errors), the SQLite store (store), the one
adapter onto the rest of gaitpref (pipeline, on generators, rollouts and renderer), the API's
JSON (views), the user study with people (user_study) and the page (static/).

It may import every package of gaitpref below it; only the commands (cli) and the
benchmarks (bench) import it."""
