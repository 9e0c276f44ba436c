"""Evaluation datasets, read from files the user supplies (never shipped).

- ``mjxmocap.datasets.h36m``: Human3.6M in its common preprocessed layouts
  and our pickle-free flat layout (also ``python -m mjxmocap.datasets.h36m``).
- ``mjxmocap.datasets.safe_pickle``: npz files with pickled objects, read
  through an allow-list unpickler.

The submodules are not imported here, so that ``python -m`` runs each
module once.
"""
