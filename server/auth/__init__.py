"""Access control: users, roles, API and worker tokens, browser sessions, the request guard."""
