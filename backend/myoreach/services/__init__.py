"""The services layer: one place for each rule about accounts, patients' sessions, passes,
metrics and the audit log, called alike by the REST API, the station recorder, the CLI and
the dashboard.

- :mod:`~myoreach.services.patients`: register and change patients (pseudonymous codes,
  demographic limits), clinical scores.
- :mod:`~myoreach.services.sessions`: plan, start and end sessions; begin, end and score
  passes; close sessions a crash left running.
- :mod:`~myoreach.services.plans`: treatment plans (the prescribed dose), the day's
  prescription, adherence (prescribed against done, week by week).
- :mod:`~myoreach.services.progress`: a patient's session means and trends per path and mode.
- :mod:`~myoreach.services.export`: a session as CSV, JSON or EDF+, streamed from the
  database.
- :mod:`~myoreach.services.reports`: printable PDF reports of a session or a patient.
- :mod:`~myoreach.services.calibrations`: MVC calibrations (values, the MVC step's trials).
- :mod:`~myoreach.services.access_settings`: log-in, token and Host settings of the
  listeners.
- :mod:`~myoreach.services.care_teams`: who may see which patient.
- :mod:`~myoreach.services.accounts`: roles and scopes, creating and changing accounts,
  revoking their tokens, the per-request authority check.
- :mod:`~myoreach.services.login`: password log-in with lock-out and bounded hashing.
- :mod:`~myoreach.services.passwords`: the argon2id hasher.
- :mod:`~myoreach.services.audit`: the append-only audit log.
- :mod:`~myoreach.services.errors`: :class:`~myoreach.services.errors.RuleError`, raised
  when a request breaks a rule (nothing written).
"""
