"""The scenarios' names and the units of their columns: data only, so that the command
line can name them without importing the implementation (numba)."""

SCENARIOS = {
    "current-step": "Current loop alone (Figs. 11-12): steps of the valve current setpoint on both solenoids, with PWM dither.",
    "cylinder-steps": "Cylinder position control (Figs. 13-14): setpoints both sides of neutral and back to zero; all four branches run.",
    "velocity-step": "Velocity PID (Fig. 15): undisturbed steps of the speed setpoint, no sensor noise.",
    "field-path": "Field path of Figs. 16-17 out and back: closed loop, and the uncontrolled run with the cylinder held (terrain calibrated to +/-21 %).",
}

COLUMN_UNITS = {
    "t": "s", "i_ref": "A", "i": "A", "i_true": "A", "spool": "A", "y_ref": "mm", "y": "mm",
    "y_meas": "mm", "branch": "1-4", "uc": "controller units (mm-equivalent)", "region": "Fig. 7 region code (1=1A,2=2A,3=3A,-3=3B,-2=2B,-1=1B)",
    "v_ref": "km/h", "v": "km/h", "v_true": "km/h", "u_vel": "cm (Gv input unit)", "dist": "m",
    "disturbance": "fraction of speed", "v_open": "km/h", "y_open": "mm", "dist_open": "m",
}
