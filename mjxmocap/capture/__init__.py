# First, before brax or mujoco.mjx: MJX without its Warp notices (see mjxmocap/_quiet_mjx.py).
from mjxmocap import _quiet_mjx  # noqa: F401
