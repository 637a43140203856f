"""The one definition of the vehicle's size: the 1/10-scale Quanser QCar, which every default assumes
(the simulate config's ``scenario.vehicle``, the SUMO vehicle type, the camera's eq. 2 target height,
the ``ttc`` baseline's boxes, the OpenStreetMap import's conflict test, the benches).

Source: Quanser QCar user manual (product specifications): body 0.425 m long, 0.192 m wide, 0.182 m
tall; 0.256 m wheelbase, the axles symmetric about the body centre. Code, defaults and tests import
these names; a configuration may still set another size.
"""

from __future__ import annotations

QCAR_LENGTH_M = 0.425
"""Body length (bumper to bumper), metres."""
QCAR_WIDTH_M = 0.192
"""Body width, metres."""
QCAR_HEIGHT_M = 0.182
"""Body height above the ground, metres."""
QCAR_WHEELBASE_M = 0.256
"""Distance between the front and rear axles, metres (the rear axle is half of it behind the centre)."""
