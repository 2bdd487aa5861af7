"""The task: omega (`omega`), each gait's envelope and the evaluation grid (`envelope`), the
gaits' contact patterns (`gaits`) and the one differentiable reward (`reward`). May import
`robot` and `errors`."""
