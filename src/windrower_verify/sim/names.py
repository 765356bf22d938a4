"""The scenarios' names and descriptions, importable without the implementation (numba,
scipy): the command-line parser reads them for ``simulate --help``."""

SCENARIOS = {
    "current-step": "Current loop alone (Figs. 11-12): steps of the valve current setpoint on both solenoids, with PWM dither.",
    "cylinder-steps": "Cylinder position control (Figs. 13-14): setpoints both sides of neutral and back to zero; all four branches run.",
    "velocity-step": "Velocity PID (Fig. 15): undisturbed steps of the speed setpoint, no sensor noise.",
    "field-path": "Field path of Figs. 16-17 out and back: closed loop, and the uncontrolled run with the cylinder held (terrain calibrated to +/-21 %).",
}
