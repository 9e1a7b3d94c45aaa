"""Camera exposure on a scaled render: what keeps a reduced-resolution run at full-resolution DN levels."""
from __future__ import annotations

from dataclasses import replace


def exposure_compensated(exp):
    """The experiment with each camera's exposure x ``render.resolution_scale²``.

    The same lens on ``1/scale``-times bigger pixels collects ``1/scale²`` the light, so a scaled
    render keeps the full-resolution DN levels (a half-resolution sway camera would clip the wall
    white). Apply it to the experiment built with every override, so a user's own exposure is
    compensated as well, not replaced."""
    s2 = exp.scenario.render.resolution_scale ** 2
    if s2 == 1.0:
        return exp
    return replace(exp, stereo_sensor=replace(exp.stereo_sensor, exposure_s=exp.stereo_sensor.exposure_s * s2),
                   sway_sensor=replace(exp.sway_sensor, exposure_s=exp.sway_sensor.exposure_s * s2))
