"""Test-only helpers of the mmam workspace (graph harness, pytest fixtures); not a runtime dependency."""
