"""Shared plumbing of the server's domains: repository helpers, dependents, validation messages."""
