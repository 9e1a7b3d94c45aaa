"""Rendering: the Mitsuba backend and adapter, the hall renderer, integrators, the lux meter, exact truth, captures and sequences, render adequacy."""
