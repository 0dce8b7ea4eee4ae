"""The services layer: one place for each rule about accounts, patients' sessions, passes,
metrics and the audit log, called alike by the REST API, the station recorder, the CLI and
the dashboard.

- :mod:`~myoreach.services.sessions`: plan, start and end sessions; begin, end and score
  passes; close sessions a crash left running.
- :mod:`~myoreach.services.accounts`: roles and scopes, creating and changing accounts,
  revoking their tokens, the per-request authority check.
- :mod:`~myoreach.services.login`: password log-in with lock-out and bounded hashing.
- :mod:`~myoreach.services.passwords`: the argon2id hasher.
- :mod:`~myoreach.services.audit`: the append-only audit log.
"""
