"""Random problems in the setup of the paper's experiments (Sec. 6.1).

Defaults are the numbers of shared/reference/experiment-setup.md: a 450 m x 450 m area, POIs at
z = 20 m, non-overlapping observation discs of radius 10 m, w_i ~ U[0, 1) (strictly positive),
v = 40, f_s = 1 Hz, and the paper's vehicle (v_max 16 m/s, a_max 17.3 m/s^2 = 90 % of
g sqrt(2.2^2 - 1), flight altitude 20 m).
"""

from __future__ import annotations

import numpy as np

from ..planning.problem import Poi, Problem, ProblemError, Vehicle

__all__ = ["paper_scenario", "PAPER_VEHICLE"]

PAPER_VEHICLE = Vehicle(v_max=16.0, a_max=17.3, altitude=20.0)
MAX_PLACEMENT_ATTEMPTS = 200_000


def paper_scenario(
    pois: int,
    seed: int,
    size: float = 450.0,
    radius: float = 10.0,
    vehicle: Vehicle = PAPER_VEHICLE,
    measurement_noise: float = 40.0,
    sampling_rate: float = 1.0,
    height: float = 20.0,
) -> Problem:
    """Draw ``pois`` non-overlapping discs uniformly in a ``size`` x ``size`` m square.

    Discs lie wholly inside the square ``[0, size]^2`` and their centres are at least
    ``2 radius`` apart (rejection sampling). The same arguments give the same problem.

    Raises:
        ProblemError: invalid arguments, or the discs do not fit.
    """
    if pois < 2:
        raise ProblemError(f"--pois: at least 2 POIs are needed, got {pois}")
    if not (np.isfinite(size) and size > 0):
        raise ProblemError(f"--size: must be > 0 m, got {size}")
    if not (np.isfinite(radius) and radius > 0):
        raise ProblemError(f"--radius: must be > 0 m, got {radius}")
    if 2 * radius > size:
        raise ProblemError(f"--radius: a disc of radius {radius} m does not fit in {size} m")
    rng = np.random.default_rng(seed)
    centres: list[np.ndarray] = []
    attempts = 0
    while len(centres) < pois:
        attempts += 1
        if attempts > MAX_PLACEMENT_ATTEMPTS:
            raise ProblemError(
                f"cannot place {pois} non-overlapping discs of radius {radius} m in a "
                f"{size} m square (placed {len(centres)} in {MAX_PLACEMENT_ATTEMPTS} attempts)"
            )
        candidate = rng.uniform(radius, size - radius, size=2)
        if all(np.hypot(*(candidate - c)) >= 2 * radius for c in centres):
            centres.append(candidate)
    noise = rng.uniform(0.0, 1.0, size=pois)
    while np.any(noise <= 0.0):  # U[0, 1) can give exactly 0; w must be > 0
        zero = noise <= 0.0
        noise[zero] = rng.uniform(0.0, 1.0, size=int(zero.sum()))
    return Problem(
        pois=tuple(
            Poi(
                id=f"p{index}",
                position=(float(c[0]), float(c[1]), float(height)),
                radius=float(radius),
                process_noise=float(w),
                measurement_noise=float(measurement_noise),
            )
            for index, (c, w) in enumerate(zip(centres, noise, strict=True))
        ),
        vehicle=vehicle,
        sampling_rate=float(sampling_rate),
    )
