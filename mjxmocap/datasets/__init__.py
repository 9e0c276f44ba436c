"""Evaluation datasets, read from files the user supplies (never shipped).

- ``mjxmocap.datasets.h36m``: Human3.6M in its common preprocessed layouts
  and our pickle-free flat layout (also ``python -m mjxmocap.datasets.h36m``).
  Its npz files with pickled objects are read through the allow-list
  unpickler of ``mjxmocap.safe_pickle`` (shared with ``body.smpl``).

The submodules are not imported here, so that ``python -m`` runs each
module once.
"""
