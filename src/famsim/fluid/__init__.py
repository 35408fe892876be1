"""Pressure dynamics of the chamber and the valves that feed it (MODEL.md section 4)."""
