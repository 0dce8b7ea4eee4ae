"""The services layer: one place for each rule about patients' sessions, passes, metrics and
the audit log, called alike by the REST API, the station recorder, the CLI and the dashboard.

- :mod:`~myoreach.services.sessions`: plan, start and end sessions; begin, end and score
  passes; close sessions a crash left running.
- :mod:`~myoreach.services.audit`: the append-only audit log.
"""
