"""The run engine: the event table, the compiled filter loop and its storage layout, the
navigator, the streaming navigator, checkpoints, health supervision, federated fusion."""
