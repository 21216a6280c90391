"""Every benchmark of docs/benchmarks.md; nothing in production imports this package.

`vantage bench` runs `engine` (reward, kernel, incremental, planner; `reference` is the
straightforward surface it compares against) and `stitch`. The server's figures are
`python -m server.bench.api`, `.storage`, `.viewer` and `.console`, which need the test
extra (httpx, playwright) and share `harness`.
"""
