"""The limits derived from the configuration's ``[specs]`` table, each written once.

The gate, the validation of the reference implementation, the claims, the Monte-Carlo
campaign and the falsification experiments all judge against these; none of them writes
the formula again.

* settling: a settling-time specification ``T`` is met up to ``T (1 + specs.settling_tolerance)``;
* damping: a damping-ratio specification ``zeta`` is met down to ``zeta - specs.damping_tolerance``;
* velocity steady state: Sec. 3.3's "zero" steady-state error, read as the larger of
  ``specs.velocity_steady_state_error`` and the speed step one position-resolution step of
  the cylinder makes (``sim.vehicle.speed_per_mm * sim.cylinder.position_resolution``),
  as a fraction of the setpoint speed.
"""

from __future__ import annotations

__all__ = ["settling_limit", "damping_limit", "velocity_steady_state_limit"]


def settling_limit(spec: float, tolerance: float) -> float:
    """The largest settling time that meets a specification.

    Parameters
    ----------
    spec : float
        The specified settling time (s).
    tolerance : float
        ``specs.settling_tolerance``, a fraction of the specification.

    Returns
    -------
    float
        ``spec * (1 + tolerance)`` (s).
    """
    return spec * (1 + tolerance)


def damping_limit(spec: float, tolerance: float) -> float:
    """The smallest damping ratio that meets a specification.

    Parameters
    ----------
    spec : float
        The specified damping ratio.
    tolerance : float
        ``specs.damping_tolerance``.

    Returns
    -------
    float
        ``spec - tolerance``.
    """
    return spec - tolerance


def velocity_steady_state_limit(params, v_ref: float) -> float:
    """The largest steady-state velocity error read as Sec. 3.3's "zero", as a fraction of
    the setpoint.

    Parameters
    ----------
    params : windrower_verify.config.Params
        The configuration (its ``specs``, ``sim.vehicle`` and ``sim.cylinder``).
    v_ref : float
        The setpoint speed (km/h); its magnitude is used.

    Returns
    -------
    float
        ``max(specs.velocity_steady_state_error,
        sim.vehicle.speed_per_mm * sim.cylinder.position_resolution / |v_ref|)``.
    """
    return max(float(params.specs.velocity_steady_state_error),
               float(params.sim.vehicle.speed_per_mm * params.sim.cylinder.position_resolution) / abs(v_ref))
