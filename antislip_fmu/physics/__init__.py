"""The plant: current amplifier, DC motor, wheel with stick-slip friction, Magic Formula tyre,
vehicle body and speed sensor, as plain Python (no FMI)."""
