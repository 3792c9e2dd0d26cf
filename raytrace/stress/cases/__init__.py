"""The stress cases, one module per group."""
