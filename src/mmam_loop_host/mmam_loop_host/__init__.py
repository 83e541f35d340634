"""The loop host: the rig loop's cores in one real-time thread (docs/architecture.md)."""
