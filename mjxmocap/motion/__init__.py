"""Motion data: mocap loaders (``formats``), retargeting onto our skeleton
(``retarget``), the bank builder (``build``), reader (``bank``) and viewer
(``show``)."""
