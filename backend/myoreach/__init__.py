"""MyoReach: sEMG-driven upper-limb rehabilitation (host side, storage, API, virtual patient)."""

__version__ = "0.1.0"
