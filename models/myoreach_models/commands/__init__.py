"""The ``myoreach`` commands of the classifiers (evaluate, train, tune, results-table, bench)."""
