"""Data sets the classifiers are trained and evaluated on."""
